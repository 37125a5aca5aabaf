"""``srvo experiment table1``: the paper's Table 1 on held-out sequences (no torch).

For each LR size (320×240 and 192×144 → 704×528) and each method, the mean PSNR, SSIM
(:mod:`srvo.sr.metrics`, ``shave = ceil(scale)``) and milliseconds per frame over the held-out
frames (every fifth sequence; noise from ``default_rng([seed, frame])``). Time is wall-clock
for one :class:`~srvo.sr.infer.SuperResolver` call (uint8 in, uint8 out, bicubic pre-upsampling
included), after one warm-up call at that size. Written as markdown and CSV.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srvo.outputs import atomic_write_text
from srvo.sr.infer import WEIGHTS_DIR, SuperResolver, shipped_files
from srvo.sr.metrics import default_shave, psnr, ssim
from srvo.sr.pairs import HR_SIZE, LR_SIZES, FramePair, iter_test_pairs, scale_of

__all__ = ["MethodSpec", "Row", "default_methods", "evaluate", "write_csv", "write_markdown"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class MethodSpec:
    """One Table 1 entry.

    Attributes:
        label: Row label.
        method: :class:`SuperResolver` method name.
        models: ONNX file per LR size (``None`` in a slot: the method's default). An empty
            mapping means the method's default everywhere.
        precision: ``"fp32"``, ``"int8"`` or ``"-"`` for classical methods.
    """

    label: str
    method: str
    models: tuple[tuple[tuple[int, int], Path | None], ...] = ()
    precision: str = "fp32"

    def model_for(self, lr_size: tuple[int, int]) -> Path | None:
        """The model file for ``lr_size`` (``None``: the default)."""
        return dict(self.models).get(lr_size)


@dataclass(frozen=True)
class Row:
    """One result row."""

    lr_size: tuple[int, int]
    label: str
    precision: str
    psnr: float
    ssim: float
    ms: float
    frames: int


def default_methods(weights: Path = WEIGHTS_DIR) -> list[MethodSpec]:
    """Classical baselines plus the shipped models (and their int8 versions when present),
    each size served by the file :func:`srvo.sr.infer.shipped_model` picks."""
    specs = [
        MethodSpec("bicubic (noisy)", "bicubic", precision="-"),
        MethodSpec("switching median + bicubic", "median_bicubic", precision="-"),
        MethodSpec("switching median + Lanczos", "median_lanczos", precision="-"),
    ]
    for name, label in (
        ("paper", "paper (Eq. 5-6)"),
        ("fast", "fast (ours: LR body)"),
        ("rt", "rt (ours: block-grid body)"),
    ):
        fp32 = shipped_files(name, LR_SIZES, HR_SIZE, weights=weights)
        if len(fp32) == len(LR_SIZES):
            specs.append(MethodSpec(label, "onnx", tuple(fp32.items()), "fp32"))
        int8 = shipped_files(name, LR_SIZES, HR_SIZE, precision="int8", weights=weights)
        if int8:
            specs.append(MethodSpec(label, "onnx", tuple(int8.items()), "int8"))
    return specs


def evaluate(
    specs: list[MethodSpec],
    sequences: list[Path],
    *,
    lr_sizes: tuple[tuple[int, int], ...] = LR_SIZES,
    hr_size: tuple[int, int] = HR_SIZE,
    frames_per_sequence: int | None = None,
    seed: int = 0,
    threads: int = 1,
) -> list[Row]:
    """Scores every method at every LR size.

    A learned method whose ``models`` has no file for an LR size is skipped at that size.

    Raises:
        ValueError: No held-out frames.
    """
    rows: list[Row] = []
    for size in lr_sizes:
        pairs: list[FramePair] = list(
            iter_test_pairs(
                sequences, size, hr_size=hr_size, seed=seed, frames_per_sequence=frames_per_sequence
            )
        )
        if not pairs:
            raise ValueError("no held-out frames to evaluate")
        shave = default_shave(scale_of(size, hr_size))
        for spec in specs:
            model = spec.model_for(size)
            if spec.method == "onnx" and model is None:
                continue
            resolver = SuperResolver(spec.method, size=hr_size, model=model, threads=threads)
            resolver(pairs[0].lr)  # warm-up: allocation and planning for this shape
            ps, ss, ts = [], [], []
            for pair in pairs:
                t0 = time.perf_counter()
                sr = resolver(pair.lr)
                ts.append(time.perf_counter() - t0)
                ps.append(psnr(sr, pair.hr, shave=shave))
                ss.append(ssim(sr, pair.hr, shave=shave))
            row = Row(
                size,
                spec.label,
                spec.precision,
                float(np.mean(ps)),
                float(np.mean(ss)),
                1e3 * float(np.median(ts)),
                len(pairs),
            )
            logger.info("%s", row)
            rows.append(row)
    return rows


def write_csv(rows: list[Row], path: str | Path) -> None:
    """Writes ``lr_size,method,precision,psnr_db,ssim,ms_per_frame,frames`` (atomically)."""
    with io.StringIO(newline="") as f:
        w = csv.writer(f)
        w.writerow(["lr_size", "method", "precision", "psnr_db", "ssim", "ms_per_frame", "frames"])
        for r in rows:
            w.writerow(
                [
                    f"{r.lr_size[0]}x{r.lr_size[1]}",
                    r.label,
                    r.precision,
                    f"{r.psnr:.4f}",
                    f"{r.ssim:.5f}",
                    f"{r.ms:.2f}",
                    r.frames,
                ]
            )
        atomic_write_text(path, f.getvalue())


def markdown(rows: list[Row], *, note: str = "") -> str:
    """The table as markdown, one block per LR size, with the gain over noisy bicubic."""
    lines = []
    if note:
        lines += [note, ""]
    lines.append(f"Machine: {platform.machine()} {platform.processor() or ''}".rstrip())
    lines.append("")
    for size in dict.fromkeys(r.lr_size for r in rows):
        block = [r for r in rows if r.lr_size == size]
        base = next((r.psnr for r in block if r.label.startswith("bicubic")), math.nan)
        lines += [
            f"### {size[0]}×{size[1]} → 704×528 ({block[0].frames} held-out frames)",
            "",
            "| method | precision | PSNR (dB) | Δ vs noisy bicubic | SSIM | ms / frame |",
            "|---|---|---|---|---|---|",
        ]
        for r in block:
            lines.append(
                f"| {r.label} | {r.precision} | {r.psnr:.2f} | {r.psnr - base:+.2f} | "
                f"{r.ssim:.4f} | {r.ms:.1f} |"
            )
        lines.append("")
    return "\n".join(lines)


def write_markdown(rows: list[Row], path: str | Path, *, note: str = "") -> None:
    """Writes :func:`markdown` to ``path`` (atomically)."""
    atomic_write_text(path, markdown(rows, note=note) + "\n")
