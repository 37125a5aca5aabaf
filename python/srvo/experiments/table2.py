"""``srvo experiment table2``: ATE and fps per sequence and method at each LR size (Table 2).

For each sequence and each of its low-cost recordings (suite manifest; 320×240 and 192×144 with
the paper's noise otherwise), the render is degraded on the fly (repeat ``r`` uses the
recording's seed + ``r``, so repeats differ in their noise and repeat 0 is the suite's folder)
and tracked as it is (``LR``) or super-resolved to the render's size by each method: bicubic,
switching median + bicubic, the shipped ``paper``, ``fast`` and ``rt`` models, and any ``--model
LABEL=FILE`` (SRCNN / VDSR where trained). A model that does not serve a scale is an error cell,
shown, not dropped.

Outputs: ``table2.md`` (per LR size: one row per method, per-sequence mean ATE ± std over
repeats and fps, the average, a rank by the completeness rule of :mod:`srvo.eval.metrics`),
``table2.csv`` (every cell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from srvo.experiments.aggregate import group_results, machine_line, write_cells_csv
from srvo.experiments.cells import Cell
from srvo.experiments.digest import engine_fingerprint, file_digest, folder_digest
from srvo.experiments.inputs import SuiteEntry
from srvo.experiments.sr_backend import BackendChoices

__all__ = ["DEFAULT_METHODS", "PAPER_TABLE2", "MethodSpec", "table2_cells", "write_report"]


@dataclass(frozen=True)
class MethodSpec:
    """One Table 2 row: label, SR method (``"none"`` for LR), an optional model file and the
    SR precision (:data:`srvo.sr.SR_PRECISIONS`; ``"auto"``: int8 where shipped, else fp32)."""

    label: str
    sr: str
    model: Path | None = None
    precision: str = "auto"

    def at(self, precision: str) -> MethodSpec:
        """This row at another SR precision, labelled ``"paper@bf16"`` (its own cells)."""
        from srvo.sr.baselines import CLASSICAL_METHODS
        from srvo.sr.infer import SR_PRECISIONS

        if self.sr == "none" or self.sr in CLASSICAL_METHODS:
            raise ValueError(f"{self.label!r} has no SR model, so no precision")
        if precision not in SR_PRECISIONS:
            raise ValueError(f"unknown SR precision {precision!r}; expected one of {SR_PRECISIONS}")
        return MethodSpec(f"{self.label}@{precision}", self.sr, self.model, precision)


DEFAULT_METHODS = (
    MethodSpec("LR", "none"),
    MethodSpec("bicubic", "bicubic"),
    MethodSpec("median+bicubic", "median_bicubic"),
    MethodSpec("paper", "paper"),
    MethodSpec("fast", "fast"),
    MethodSpec("rt", "rt"),
)
"""The rows we can run without training (SRCNN / VDSR come with ``--model``); ``rt`` is the
real-time model, the one fast enough to sit in front of the odometry."""

PAPER_TABLE2 = {
    (320, 240): {"LR": 0.578, "bicubic": 0.597, "SRCNN": 0.564, "VDSR": 0.509, "proposed": 0.366},
    (192, 144): {"LR": 0.647, "bicubic": 0.943, "SRCNN": 0.948, "VDSR": 0.618, "proposed": 0.548},
}
"""The paper's mean RMSE (m) over its ten TUM monoVO test sequences, for the report."""


def _model_digest(spec: MethodSpec, lr: tuple[int, int], hr: tuple[int, int]) -> str | None:
    from srvo.sr.infer import LEARNED_METHODS, file_precision, shipped_model

    if spec.model is not None:
        return file_digest(spec.model)
    if spec.sr not in LEARNED_METHODS:
        return None
    try:
        return file_digest(shipped_model(spec.sr, lr, hr, precision=file_precision(spec.precision)))
    except (ValueError, FileNotFoundError):
        return None  # the cell records the error


def table2_cells(
    entries: list[SuiteEntry],
    methods: tuple[MethodSpec, ...] = DEFAULT_METHODS,
    *,
    sizes: tuple[tuple[int, int], ...] | None = None,
    repeats: int = 1,
    preset: str = "default",
    max_frames: int | None = None,
    backends: BackendChoices | None = None,
) -> list[Cell]:
    """The grid: sequence × recording (smaller than the render, or in ``sizes``) × method ×
    repeat.

    ``backends`` fixes the SR backend of each learned row and LR size (it enters the cells'
    keys; :mod:`srvo.experiments.sr_backend`); without it each cell's ``"auto"`` chooses for
    itself when its model loads.
    """
    from srvo.sr.baselines import CLASSICAL_METHODS

    engine = engine_fingerprint()
    cells = []
    for e in entries:
        digest = folder_digest(e.groundtruth)
        hr = (e.width, e.height)
        for spec_in in e.inputs:
            lr = (spec_in.width, spec_in.height)
            if sizes is not None and lr not in sizes:
                continue
            if sizes is None and lr[0] >= e.width:
                continue  # nothing to super-resolve
            for m in methods:
                model_digest = _model_digest(m, lr, hr)
                # Only a named precision enters the key: "auto" cells keep theirs.
                extra: dict[str, Any] = {}
                if m.precision != "auto":
                    extra["sr_precision"] = m.precision
                if backends is not None and m.sr != "none" and m.sr not in CLASSICAL_METHODS:
                    backend = backends.backend_for(
                        m.sr,
                        model=m.model,
                        model_digest=model_digest,
                        lr_size=lr,
                        hr_size=hr,
                        precision=m.precision,
                    )
                    if backend is not None:
                        extra["sr_backend"] = backend
                for r in range(repeats):
                    cells.append(
                        Cell(
                            "table2",
                            e.name,
                            str(e.groundtruth),
                            digest,
                            lr,
                            spec_in.preset,
                            spec_in.seed + r,
                            m.label,
                            m.sr,
                            None if m.sr == "none" else hr,
                            None if m.model is None else str(m.model),
                            model_digest,
                            r,
                            preset,
                            max_frames,
                            engine,
                            extra=dict(extra),
                        )
                    )
    return cells


def _input(r: dict[str, Any]) -> str:
    w, h = r["cell"]["input_size"]
    return f"{w}x{h} {r['cell']['camera']}"


def _cell_text(g: Any) -> str:
    if not g.ok:
        return f"failed ({g.count - len(g.ok)}/{g.count})"
    mean, std = g.mean("ate_rmse_m"), g.std("ate_rmse_m")
    spread = f" ± {1e3 * std:.1f}" if g.count > 1 else ""
    note = f" ({g.count - len(g.ok)} failed)" if len(g.ok) < g.count else ""
    return f"{1e3 * mean:.1f}{spread}{note}"


def write_report(results: list[dict[str, Any]], out: Path, *, workers: str) -> str:
    """Writes ``table2.md`` and ``table2.csv`` into ``out``; returns the markdown."""
    from srvo.eval import ranking_key
    from srvo.outputs import atomic_write_text

    write_cells_csv(results, out / "table2.csv")
    sequences = list(dict.fromkeys(r["cell"]["sequence"] for r in results))
    groups = group_results(
        results, lambda r: (_input(r), r["cell"]["method"], r["cell"]["sequence"])
    )
    lines = [
        "# Table 2: odometry on LR and super-resolved frames",
        "",
        machine_line(workers),
        "",
        "ATE RMSE in mm after Sim(3) alignment, mean ± std over the repeats that did not fail "
        "(repeats differ in their noise); fps = frames / wall clock of the whole cell (reading, "
        "degradation, SR, odometry), beside the other workers' cells if any. *failed*: the "
        "completeness rule (under 90 % of the frames estimated) or an impossible cell; reasons "
        "below and in table2.csv. Rank: by mean ATE, every method with a failure after every "
        "method without.",
        "",
    ]
    backends: dict[str, set[str]] = {}
    for r in results:
        if r.get("sr_backend"):
            backends.setdefault(r["cell"]["method"], set()).add(str(r["sr_backend"]))
    if backends:
        # More than one name on a row: some of its cells were left to choose for themselves.
        text = "; ".join(f"{m} {' + '.join(sorted(b))}" for m, b in backends.items())
        lines += [f"SR backends: {text}.", ""]
    failures: list[str] = []
    for size in dict.fromkeys(_input(r) for r in results):
        methods = list(dict.fromkeys(r["cell"]["method"] for r in results if _input(r) == size))
        header = " | ".join(sequences)
        lines += [
            f"## {size}",
            "",
            f"| method | {header} | avg ATE | avg fps | rank |",
            "|---|" + "---|" * (len(sequences) + 3),
        ]
        rows = []
        for m in methods:
            per_seq = [groups.get((size, m, s)) for s in sequences]
            present = [g for g in per_seq if g is not None]
            means = [g.mean("ate_rmse_m") for g in present if g.ok]
            avg = sum(means) / len(means) if len(means) == len(present) and means else math.nan
            fps = [g.mean("fps") for g in present if g.ok]
            # Ranking sees failed cells too: their completeness, and their ATE where they have one.
            completeness = min((g.completeness for g in present), default=0.0)
            every = [g.mean("ate_rmse_m", ok_only=False) for g in present]
            rank_rmse = avg if math.isfinite(avg) else sum(every) / max(len(every), 1)
            score = SimpleNamespace(rmse=rank_rmse, completeness=completeness)
            rows.append((m, per_seq, avg, fps, score))
            for s, g in zip(sequences, per_seq, strict=True):
                if g is not None and g.failures():
                    failures.append(f"- {size} {m} {s}: {g.failures()}")
        order = sorted(rows, key=lambda row: ranking_key(row[4], min_completeness=0.9))
        rank = {row[0]: k + 1 for k, row in enumerate(order)}
        for m, per_seq, avg, fps, _ in rows:
            cells_text = " | ".join("–" if g is None else _cell_text(g) for g in per_seq)
            avg_text = f"{1e3 * avg:.1f}" if math.isfinite(avg) else "failed"
            fps_text = f"{sum(fps) / len(fps):.1f}" if fps else "–"
            lines.append(f"| {m} | {cells_text} | {avg_text} | {fps_text} | {rank[m]} |")
        lines.append("")
    lines += [
        "The paper's mean RMSE (m, DSO on ten TUM monoVO test sequences): "
        + "; ".join(
            f"{w}x{h}: " + ", ".join(f"{k} {v:.3f}" for k, v in row.items())
            for (w, h), row in PAPER_TABLE2.items()
        )
        + ". Their sequences are real, long and metric; ours are short renders, so compare the "
        "ordering of the methods, not the magnitudes.",
        "",
    ]
    if failures:
        lines += ["Cells that failed or could not run:", "", *failures, ""]
    text = "\n".join(lines)
    atomic_write_text(out / "table2.md", text)
    return text
