"""From cell results to report numbers: groups over repeats, CSV, machine line.

A group's ATE is the mean (and population std) over its repeats whose status is ``ok``; cells
that failed or could not run are counted and named, never averaged in silently.
"""

from __future__ import annotations

import csv
import io
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from srvo.machine import cpu_model

__all__ = ["CSV_FIELDS", "Group", "group_results", "machine_line", "write_cells_csv"]

CSV_FIELDS = (
    "sequence",
    "input",
    "method",
    "repeat",
    "status",
    "ate_rmse_m",
    "ate_paper_rmse_m",
    "completeness",
    "tracked",
    "frames",
    "fps",
    "sr_ms",
    "vo_ms",
    "reason",
    "key",
)


@dataclass(frozen=True)
class Group:
    """The repeats of one (sequence, input, method)."""

    cells: tuple[dict[str, Any], ...]

    @property
    def ok(self) -> list[dict[str, Any]]:
        """Cells that are neither failed nor errors."""
        return [c for c in self.cells if c["status"] == "ok"]

    @property
    def count(self) -> int:
        """Repeats."""
        return len(self.cells)

    def mean(self, name: str, *, ok_only: bool = True) -> float:
        """Mean of a numeric field over the ok cells (NaN if none)."""
        values = [c.get(name) for c in (self.ok if ok_only else self.cells)]
        finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
        return float(np.mean(finite)) if finite else math.nan

    def std(self, name: str) -> float:
        """Population std of a field over the ok cells (NaN if none)."""
        finite = [float(c[name]) for c in self.ok if c.get(name) is not None]
        return float(np.std(finite)) if finite else math.nan

    @property
    def completeness(self) -> float:
        """Lowest completeness over the repeats (errors count as 0)."""
        return min(float(c.get("completeness", 0.0) or 0.0) for c in self.cells)

    def failures(self) -> str:
        """``""``, or e.g. ``"2/3 failed"`` with the first reason."""
        bad = [c for c in self.cells if c["status"] != "ok"]
        if not bad:
            return ""
        return f"{len(bad)}/{self.count} {bad[0]['status']}: {bad[0].get('reason')}"


def group_results(
    results: Iterable[dict[str, Any]], key: Callable[[dict[str, Any]], tuple[Any, ...]]
) -> dict[tuple[Any, ...], Group]:
    """Results grouped by ``key`` (insertion order kept)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in results:
        groups.setdefault(key(r), []).append(r)
    return {k: Group(tuple(v)) for k, v in groups.items()}


def write_cells_csv(results: Iterable[dict[str, Any]], path: Path) -> None:
    """Every cell, one row each (:data:`CSV_FIELDS`), atomically."""
    from srvo.outputs import atomic_write_text

    with io.StringIO(newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(CSV_FIELDS)
        for r in results:
            cell = r["cell"]
            w, h = cell["input_size"]
            writer.writerow(
                [
                    cell["sequence"],
                    f"{w}x{h}_{cell['camera']}",
                    cell["method"],
                    cell["repeat"],
                    r["status"],
                    *(
                        "" if r.get(f) is None else f"{r[f]:.6g}"
                        for f in ("ate_rmse_m", "ate_paper_rmse_m", "completeness")
                    ),
                    r.get("tracked", ""),
                    r.get("frames", ""),
                    *("" if r.get(f) is None else f"{r[f]:.4g}" for f in ("fps", "sr_ms", "vo_ms")),
                    r.get("reason") or "",
                    r["key"],
                ]
            )
        atomic_write_text(path, handle.getvalue())


def machine_line(workers: str) -> str:
    """Date, CPU, how the cells ran and the odometry's threads (timings depend on all four).

    The engine's thread pool takes every core unless ``RAYON_NUM_THREADS`` says otherwise, so
    two cells at a time on two cores each oversubscribe the machine.
    """
    import os

    threads = os.environ.get("RAYON_NUM_THREADS") or f"{os.cpu_count()} (all cores)"
    return (
        f"{time.strftime('%Y-%m-%d')}, {cpu_model()}, {os.cpu_count()} logical CPUs; "
        f"cells ran {workers}; odometry threads per cell: {threads}"
    )
