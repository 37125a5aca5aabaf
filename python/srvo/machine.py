"""The machine a result was measured on, for the headers of benches and reports.

Speeds on our machines differ by up to 5× (AMX/VNNI or not), so every timing names its CPU.
"""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

__all__ = ["cli_peak_rss", "cpu_model"]

_CLI_CHILD = (
    "import resource, sys; from srvo.cli import main; rc = main(sys.argv[1:]); "
    "print('MAXRSS', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); raise SystemExit(rc)"
)


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what :mod:`platform` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def cli_peak_rss(argv: list[str]) -> tuple[str, float]:
    """Runs ``srvo ARGV`` in a fresh Python process; its standard output and peak RSS (MiB).

    A fresh process per run, so each peak is that run's own (``ru_maxrss``; Linux reports KiB).

    Raises:
        subprocess.CalledProcessError: The command failed.
    """
    done = subprocess.run(
        [sys.executable, "-c", _CLI_CHILD, *argv], capture_output=True, text=True, check=True
    )
    text, _, tail = done.stdout.rpartition("MAXRSS")
    return text, int(tail.strip()) / 1024.0
