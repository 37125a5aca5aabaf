"""``srvo demo`` end to end on a short sequence, in a process where torch cannot be imported."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

_NO_TORCH = (
    "import sys; sys.modules['torch'] = None; from srvo.cli import main; "
    "raise SystemExit(main(sys.argv[1:]))"
)


def test_demo_without_torch(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run(
        [sys.executable, "-c", _NO_TORCH, "demo", "--out", str(out), "--frames", "12"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    report = (out / "report.md").read_text()
    table = [line for line in report.splitlines() if line.startswith("| ")]
    assert [row.split("|")[1].strip() for row in table[1:]] == [
        "original 704x528",
        "LR 320x240",
        "bicubic",
        "median+bicubic",
        "fast SR",
    ]
    assert table[0] in done.stdout  # the printed table is the report's
    for name in ("trajectories.png", "sr_crops.png"):
        assert (out / name).stat().st_size > 10_000
    for run in ("original", "lr", "bicubic", "median_bicubic", "fast"):
        assert (out / "runs" / run / "trajectory.txt").is_file()
        assert (out / "runs" / run / "metrics.json").is_file()
