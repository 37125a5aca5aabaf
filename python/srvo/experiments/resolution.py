"""``srvo experiment resolution``: ATE and time per frame against input resolution (Figs. 2, 3).

Each clean sequence is resampled (antialiased bicubic, the ``clean`` camera preset: no noise) to
4:3 sizes ``W × 3W/4`` and tracked. Outputs: ``resolution.md`` (the table and the chosen knee),
``resolution.csv`` (every cell), ``resolution_heatmap.png`` (ATE per sequence and width, like
Fig. 2) and ``resolution_curves.png`` (mean ATE and ms per frame against width, knee in red,
like Fig. 3).

The knee: the smallest width at which no cell failed and whose mean ATE over sequences is within
:data:`KNEE_TOLERANCE` of the lowest mean ATE of any such width (the paper chose 704×528 where
"RMSE ... makes no big difference" beyond). Sizes above a source's own are upsampled and add no
information; a size too small for the odometry's pyramid is recorded as an error, not dropped
(all the default widths run: 160×120 has three levels). ``srvo suite resolution`` renders the
``ideal`` suite's paths at 1280×960, so every default width is a reduction
(``bench/results/resolution.md``).

The odometry is deterministic: repeats of a cell give the same trajectory, and measure only the
spread of the timing.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from srvo.experiments.aggregate import Group, group_results, machine_line, write_cells_csv
from srvo.experiments.cells import Cell
from srvo.experiments.digest import engine_fingerprint, folder_digest
from srvo.experiments.inputs import SuiteEntry

__all__ = ["DEFAULT_WIDTHS", "KNEE_TOLERANCE", "choose_knee", "resolution_cells", "write_report"]

DEFAULT_WIDTHS = (160, 224, 320, 416, 512, 608, 704, 800, 960, 1280)
"""4:3 widths of the study (the paper's span, 160 to 1280)."""

KNEE_TOLERANCE = 0.10
"""A width is "as good" when its mean ATE is within 10 % of the best."""


def resolution_cells(
    entries: list[SuiteEntry],
    widths: tuple[int, ...] = DEFAULT_WIDTHS,
    *,
    repeats: int = 1,
    preset: str = "default",
    max_frames: int | None = None,
) -> list[Cell]:
    """The grid: every sequence × width × repeat.

    Raises:
        ValueError: A width not a multiple of 4 (4:3 needs an integer height).
    """
    for w in widths:
        if w % 4 or w < 16:
            raise ValueError(f"widths must be multiples of 4 and at least 16, got {w}")
    engine = engine_fingerprint()
    cells = []
    for e in entries:
        digest = folder_digest(e.groundtruth)
        for w in widths:
            for r in range(repeats):
                cells.append(
                    Cell(
                        "resolution",
                        e.name,
                        str(e.groundtruth),
                        digest,
                        (w, w * 3 // 4),
                        "clean",
                        0,
                        "original",
                        "none",
                        None,
                        None,
                        None,
                        r,
                        preset,
                        max_frames,
                        engine,
                    )
                )
    return cells


def _width(r: dict[str, Any]) -> int:
    return int(r["cell"]["input_size"][0])


def choose_knee(per_width: dict[int, Group]) -> int | None:
    """The knee width (module docstring), ``None`` if every width had a failure."""
    clean = {w: g.mean("ate_rmse_m") for w, g in per_width.items() if len(g.ok) == g.count}
    clean = {w: v for w, v in clean.items() if math.isfinite(v)}
    if not clean:
        return None
    best = min(clean.values())
    return min(w for w, v in clean.items() if v <= (1 + KNEE_TOLERANCE) * best)


def write_report(results: list[dict[str, Any]], out: Path, *, workers: str) -> str:
    """Writes the markdown, CSV and figures into ``out``; returns the markdown."""
    from srvo.outputs import atomic_write_text

    write_cells_csv(results, out / "resolution.csv")
    sequences = list(dict.fromkeys(r["cell"]["sequence"] for r in results))
    widths = sorted({_width(r) for r in results})
    cells = group_results(results, lambda r: (r["cell"]["sequence"], _width(r)))
    per_width = group_results(results, lambda r: (_width(r),))
    widths_groups = {w[0]: g for w, g in per_width.items()}
    knee = choose_knee(widths_groups)
    lines = [
        "# ATE and time per frame against input resolution",
        "",
        machine_line(workers),
        "",
        "ATE RMSE in mm (Sim(3)); a dash is a failed or impossible cell (see resolution.csv).",
        "",
        "| sequence | " + " | ".join(f"{w}x{w * 3 // 4}" for w in widths) + " |",
        "|---|" + "---|" * len(widths),
    ]
    for s in sequences:
        row = []
        for w in widths:
            g = cells.get((s, w))
            value = g.mean("ate_rmse_m") if g is not None else math.nan
            row.append(f"{1e3 * value:.1f}" if math.isfinite(value) else "–")
        lines.append(f"| {s} | " + " | ".join(row) + " |")
    lines.append(
        "| **mean ATE (mm)** | "
        + " | ".join(_mm(widths_groups[w].mean("ate_rmse_m")) for w in widths)
        + " |"
    )
    lines.append(
        "| **ms / frame (odometry)** | "
        + " | ".join(_num(widths_groups[w].mean("vo_ms")) for w in widths)
        + " |"
    )
    lines.append(
        "| **cells not ok** | "
        + " | ".join(str(widths_groups[w].count - len(widths_groups[w].ok)) for w in widths)
        + " |"
    )
    lines += [
        "",
        f"Chosen knee: **{knee}x{knee * 3 // 4}**"
        if knee
        else "Chosen knee: none (every width had a failed cell)",
        f"(smallest width without failures within {100 * KNEE_TOLERANCE:.0f} % of the best mean "
        "ATE; the paper chose 704x528).",
        "",
        "![heat map](resolution_heatmap.png)",
        "",
        "![curves](resolution_curves.png)",
        "",
    ]
    failures = [(k, g.failures()) for k, g in cells.items() if g.failures()]
    if failures:
        lines += ["Cells that failed or could not run:", ""]
        lines += [f"- {k[0]} {k[1]}x{k[1] * 3 // 4}: {text}" for k, text in failures]
        lines.append("")
    text = "\n".join(lines)
    atomic_write_text(out / "resolution.md", text)
    _heatmap(cells, sequences, widths).savefig(out / "resolution_heatmap.png", dpi=110)
    _curves(widths_groups, widths, knee).savefig(out / "resolution_curves.png", dpi=110)
    return text


def _mm(value: float) -> str:
    return f"{1e3 * value:.1f}" if math.isfinite(value) else "–"


def _num(value: float) -> str:
    return f"{value:.1f}" if math.isfinite(value) else "–"


def _heatmap(
    cells: dict[tuple[Any, ...], Group], sequences: list[str], widths: list[int]
) -> Figure:
    grid = np.full((len(sequences), len(widths)), np.nan)
    for i, s in enumerate(sequences):
        for j, w in enumerate(widths):
            g = cells.get((s, w))
            if g is not None:
                grid[i, j] = 1e3 * g.mean("ate_rmse_m")
    fig = Figure(
        figsize=(1.0 + 0.8 * len(widths), 1.5 + 0.45 * len(sequences)), layout="constrained"
    )
    ax = fig.add_subplot(1, 1, 1)
    ax.set_facecolor("0.85")  # failed cells show as grey
    image = ax.imshow(np.ma.masked_invalid(grid), cmap="viridis_r", aspect="auto")
    ax.set_xticks(range(len(widths)), [str(w) for w in widths], rotation=45)
    ax.set_yticks(range(len(sequences)), sequences)
    ax.set_xlabel("input width (4:3)")
    ax.set_title("ATE RMSE (mm) per sequence and resolution; grey: failed")
    fig.colorbar(image, ax=ax, label="ATE RMSE (mm)")
    return fig


def _curves(groups: dict[int, Group], widths: list[int], knee: int | None) -> Figure:
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ate_ax, time_ax = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ate = [1e3 * groups[w].mean("ate_rmse_m") for w in widths]
    ms = [groups[w].mean("vo_ms") for w in widths]
    ate_ax.plot(widths, ate, "o-")
    time_ax.plot(widths, ms, "o-")
    if knee is not None:
        k = widths.index(knee)
        ate_ax.plot([knee], [ate[k]], "o", color="red", markersize=10, label=f"knee {knee}")
        time_ax.plot([knee], [ms[k]], "o", color="red", markersize=10, label=f"knee {knee}")
        ate_ax.legend()
        time_ax.legend()
    ate_ax.set_xlabel("input width (4:3)")
    ate_ax.set_ylabel("mean ATE RMSE (mm)")
    ate_ax.set_title("RMSE against resolution")
    time_ax.set_xlabel("input width (4:3)")
    time_ax.set_ylabel("odometry ms per frame")
    time_ax.set_title("time against resolution")
    for ax in (ate_ax, time_ax):
        ax.grid(True, alpha=0.3)
    return fig
