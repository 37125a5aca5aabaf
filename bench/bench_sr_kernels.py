"""SR generalisation: PSNR/SSIM of every method per camera reduction kernel, on held-out
renders and on held-out real photographs.

Run: ``python bench/bench_sr_kernels.py DATA`` where DATA is the folder of sequences the shipped
weights were trained on (``python/srvo/sr/weights/MODEL_CARD.md``; its test split, every fifth
sequence, gives the held-out renders). A learned model that has only seen the paper's
degradation (antialiased bicubic + 0.4 % salt-and-pepper) may not hold up on a camera whose
sensor integrates pixel areas, or on plain (aliased) decimation, or on real photographs. So
every method is scored, on the same inputs in one run, for each reduction kernel of
:data:`srvo.sr.augment.KERNELS`, each followed by 8-bit rounding and 0.4 % salt-and-pepper
(``default_rng([0, frame])``), at 320×240 and 192×144 → 704×528 (renders) and at the same
scales (11/5, 11/3) on the photographs :data:`srvo.sr.augment.HELD_OUT_PHOTOS`, which no
training reads. The super-resolution issue's quality targets are checked per table as PASS/FAIL
lines: ``paper`` ≥ 1 dB and ``fast`` ≥ 2.5 dB over the switching median + bicubic.

``--model LABEL=FILE.onnx[,FILE.onnx]`` adds a candidate (each file serves the LR size its scale
gives; files of a model of any scale, like ``paper``, serve 320×240 and 192×144 in the
order given), e.g. a retrained model before it is shipped; ``--as paper`` / ``--as fast`` checks a
candidate against that model's target. Timing is not measured here (see ``bench_sr.py``); all
learned models run through onnxruntime fp32. Results go to ``bench/results/NAME.md`` and
``.csv`` (written atomically).
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import io
import os
import shlex
import sys
import time
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from srvo.machine import cpu_model
from srvo.outputs import atomic_write_text
from srvo.sr.augment import HELD_OUT_PHOTOS, KERNELS
from srvo.sr.infer import LEARNED_METHODS, SuperResolver, files_for_sizes, shipped_files
from srvo.sr.metrics import default_shave, psnr, ssim
from srvo.sr.pairs import (
    HR_SIZE,
    LR_SIZES,
    FramePair,
    find_sequences,
    iter_photo_pairs,
    iter_test_pairs,
    scale_of,
    split_train_val_test,
)

RESULTS = Path(__file__).resolve().parent / "results"
BASELINE = "switching median + bicubic"
TARGET_DB = {"paper": 1.0, "fast": 2.5}  # margin over BASELINE, per table
KERNEL_TEXT = {
    "bicubic_aa": "antialiased bicubic (the paper's; the shipped models' training kernel)",
    "area": "pixel area (what a low-resolution sensor integrates)",
    "decimate": "plain cubic decimation (no prefilter, aliased)",
}
TEXTURED = "texture photos"
CONTENTS = ("renders", "photos", TEXTURED)
"""What a table scores: the held-out renders, the held-out photographs, and (``--texture-photos``,
no targets) the photos that were the held-out set until 2026-12-25 and texture every render."""
TEXTURE_PHOTOS = ("camera", "coffee", "gravel")
CLASSICAL = (
    ("bicubic", "bicubic (noisy)"),
    ("median_bicubic", BASELINE),
    ("median_lanczos", "switching median + Lanczos"),
)


@dataclass(frozen=True)
class Candidate:
    """A learned model: its label, the model whose target it answers to, a file per LR size."""

    label: str
    role: str
    files: dict[tuple[int, int], Path]


@dataclass(frozen=True)
class Row:
    """Mean quality of one method on one set of inputs."""

    content: str  # one of CONTENTS
    kernel: str
    size: tuple[int, int]  # the renders' LR size (photos: the same scale)
    label: str
    psnr: float
    ssim: float
    frames: int


def shipped_candidates() -> list[Candidate]:
    """The shipped fp32 models."""
    out = []
    for label in LEARNED_METHODS:
        out.append(Candidate(label, label, shipped_files(label, LR_SIZES, HR_SIZE)))
    return out


def extra_candidate(item: str, role: str) -> Candidate:
    """``LABEL=FILE.onnx[,FILE.onnx]``: which file serves which size as
    :func:`srvo.sr.infer.files_for_sizes` says."""
    label, sep, names = item.partition("=")
    if not sep or not label:
        raise SystemExit(f"--model must be LABEL=FILE.onnx[,FILE.onnx], got {item!r}")
    try:
        files = files_for_sizes(names.split(","), LR_SIZES, HR_SIZE)
    except ValueError as error:
        raise SystemExit(f"--model {item}: {error}") from error
    return Candidate(label, role, files)


def score(
    method: str, model: Path | None, pairs: list[FramePair], scale: Fraction
) -> tuple[float, float]:
    """Mean PSNR and SSIM of one method over ``pairs`` (one resolver per output size)."""
    shave = default_shave(scale)
    ps, ss = [], []
    cache: dict[tuple[int, int], SuperResolver] = {}
    for pair in pairs:
        size = (pair.hr.shape[1], pair.hr.shape[0])
        if size not in cache:
            if model is not None:
                cache[size] = SuperResolver("onnx", size=size, model=model, backend="onnxruntime")
            else:
                cache[size] = SuperResolver(method, size=size)
        out = cache[size](pair.lr)
        ps.append(psnr(out, pair.hr, shave=shave))
        ss.append(ssim(out, pair.hr, shave=shave))
    return float(np.mean(ps)), float(np.mean(ss))


def evaluate(
    content: str,
    kernel: str,
    size: tuple[int, int],
    pairs: list[FramePair],
    candidates: list[Candidate],
) -> list[Row]:
    """Every classical method and every candidate serving ``size`` on one set of inputs."""
    scale = scale_of(size)
    rows = []
    for method, label in CLASSICAL:
        p, s = score(method, None, pairs, scale)
        rows.append(Row(content, kernel, size, label, p, s, len(pairs)))
    for cand in candidates:
        model = cand.files.get(size)
        if model is not None:
            p, s = score("onnx", model, pairs, scale)
            rows.append(Row(content, kernel, size, cand.label, p, s, len(pairs)))
    for r in rows:
        print(f"{content} {kernel} {size}: {r.label} {r.psnr:.2f} dB {r.ssim:.4f}", flush=True)
    return rows


def _pf(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def checks(rows: list[Row], candidates: list[Candidate]) -> list[str]:
    """The targets per table: ``paper``/``fast`` (and candidates in their role) over BASELINE."""
    out = []
    groups = sorted({(r.content, r.kernel, r.size) for r in rows}, key=_group_order)
    for content, kernel, size in groups:
        key = (content, kernel, size)
        block = {r.label: r for r in rows if (r.content, r.kernel, r.size) == key}
        base = block.get(BASELINE)
        if base is None or content == TEXTURED:
            continue
        for cand in candidates:
            target = TARGET_DB.get(cand.role)
            r = block.get(cand.label)
            if target is None or r is None:
                continue
            gain = r.psnr - base.psnr
            out.append(
                f"- {content}, {kernel}, {_size_text(content, size)}: {cand.label} "
                f"{gain:+.3f} dB over {BASELINE} (target ≥ +{target:.1f}): {_pf(gain >= target)}"
            )
    return out


def _group_order(g: tuple[str, str, tuple[int, int]]) -> tuple[int, int, int]:
    content, kernel, size = g
    return (LR_SIZES.index(size), CONTENTS.index(content), KERNELS.index(kernel))


def _size_text(content: str, size: tuple[int, int]) -> str:
    if content == "renders":
        return f"{size[0]}×{size[1]} → 704×528"
    s = scale_of(size)
    return f"×{s.numerator}/{s.denominator}"


def markdown(rows: list[Row]) -> str:
    lines = []
    labels = list(dict.fromkeys(r.label for r in rows))
    for size in LR_SIZES:
        for content in CONTENTS:
            block = [r for r in rows if r.size == size and r.content == content]
            if not block:
                continue
            kernels = [k for k in KERNELS if any(r.kernel == k for r in block)]
            frames = block[0].frames
            lines += [
                f"### {content}, {_size_text(content, size)} ({frames} frames)",
                "",
                "| method | " + " | ".join(f"{k} PSNR / SSIM" for k in kernels) + " |",
                "|---|" + "---|" * len(kernels),
            ]
            for label in labels:
                cells = []
                for k in kernels:
                    found = [r for r in block if r.kernel == k and r.label == label]
                    cells.append(f"{found[0].psnr:.2f} / {found[0].ssim:.4f}" if found else "–")
                if any(c != "–" for c in cells):
                    lines.append(f"| {label} | " + " | ".join(cells) + " |")
            lines.append("")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("data", type=Path, help="folder of sequences (every fifth is test)")
    parser.add_argument("--frames-per-sequence", type=int, default=3)
    parser.add_argument("--kernels", default=",".join(KERNELS), help="comma-separated")
    parser.add_argument("--no-photos", action="store_true", help="renders only")
    parser.add_argument(
        "--texture-photos",
        action="store_true",
        help=f"also score {', '.join(TEXTURE_PHOTOS)} (the held-out photos until 2026-12-25; "
        "they texture every render, so no target is checked on them)",
    )
    parser.add_argument("--no-shipped", action="store_true", help="only --model candidates")
    parser.add_argument(
        "--model", action="append", default=[], metavar="LABEL=FILE.onnx[,FILE.onnx]"
    )
    parser.add_argument(
        "--as",
        dest="roles",
        action="append",
        default=[],
        choices=sorted(TARGET_DB),
        help="the target each --model answers to (in order; default: none)",
    )
    parser.add_argument("--note", default="", help="a line for the report (e.g. what changed)")
    parser.add_argument("--name", default="sr_kernels", help="results file stem")
    args = parser.parse_args()
    kernels = [k for k in args.kernels.split(",") if k]
    if not kernels or set(kernels) - set(KERNELS):
        parser.error(f"--kernels must be a subset of {','.join(KERNELS)}")
    if len(args.roles) > len(args.model):
        parser.error("more --as than --model")
    split = split_train_val_test(find_sequences(args.data))
    if not split.test:
        parser.error(f"{args.data}: no test sequences")
    candidates = [] if args.no_shipped else shipped_candidates()
    roles = args.roles + [""] * (len(args.model) - len(args.roles))
    candidates += [extra_candidate(m, role) for m, role in zip(args.model, roles, strict=True)]
    t0 = time.perf_counter()
    load_before = os.getloadavg()
    rows: list[Row] = []
    for size in LR_SIZES:
        for kernel in kernels:
            pairs = list(
                iter_test_pairs(
                    split.test, size, frames_per_sequence=args.frames_per_sequence, kernel=kernel
                )
            )
            rows += evaluate("renders", kernel, size, pairs, candidates)
            if not args.no_photos:
                photos = list(iter_photo_pairs(scale_of(size), kernel=kernel))
                if photos:
                    rows += evaluate("photos", kernel, size, photos, candidates)
            if args.texture_photos:
                pairs = list(iter_photo_pairs(scale_of(size), kernel=kernel, names=TEXTURE_PHOTOS))
                rows += evaluate(TEXTURED, kernel, size, pairs, candidates)
    minutes = (time.perf_counter() - t0) / 60
    photo_names = ", ".join(HELD_OUT_PHOTOS)
    head = [
        f"# SR per reduction kernel ({dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')})",
        "",
        f"`python bench/bench_sr_kernels.py {shlex.join(sys.argv[1:])}`, one run "
        f"({minutes:.1f} min).",
        "",
        f"- CPU: {cpu_model()}, {os.cpu_count()} logical CPUs; load average {load_before[0]:.1f} "
        "at the start (quality only; no timings here).",
        f"- Held-out renders: {', '.join(p.name for p in split.test)} (the test split, "
        f"{args.frames_per_sequence} frames each, 704×528 ground truth). Held-out photographs "
        f"(shipped in scikit-image and matplotlib; never trained on, and none of them a texture "
        f"of the renders): {photo_names}, centre-cropped to multiples of 11 px, at the renders' "
        "scales 11/5 and 11/3."
        + (
            f" Texture photos: {', '.join(TEXTURE_PHOTOS)}, cropped and degraded the same way "
            "(the held-out photos until 2026-12-25; they texture every render, training ones too)."
            if args.texture_photos
            else ""
        ),
        "- Degradation: the kernel named in each column to the LR grid, 8-bit rounding, 0.4 % "
        "salt-and-pepper (`default_rng([0, frame])`). Kernels: "
        + "; ".join(f"`{k}` {KERNEL_TEXT[k]}" for k in kernels)
        + ".",
        "- PSNR/SSIM (Wang 2004) on uint8 outputs, shave ceil(scale); learned models through "
        "onnxruntime fp32: "
        + "; ".join(
            f"{c.label} = {', '.join(str(_rel(p)) for p in c.files.values())}" for c in candidates
        )
        + ".",
    ]
    if args.note:
        head.append(f"- {args.note}")
    text = "\n".join(head) + "\n\n" + markdown(rows)
    text += "\n## Targets (margin over the switching median + bicubic)\n\n"
    text += "\n".join(checks(rows, candidates)) + "\n"
    RESULTS.mkdir(exist_ok=True)
    atomic_write_text(RESULTS / f"{args.name}.md", text)
    buffer = io.StringIO(newline="")
    w = csv.writer(buffer)
    w.writerow(["content", "kernel", "lr_size", "method", "psnr_db", "ssim", "frames"])
    for r in rows:
        w.writerow(
            [
                r.content,
                r.kernel,
                f"{r.size[0]}x{r.size[1]}",
                r.label,
                f"{r.psnr:.4f}",
                f"{r.ssim:.5f}",
                r.frames,
            ]
        )
    atomic_write_text(RESULTS / f"{args.name}.csv", buffer.getvalue())
    print(text)
    return 0


def _rel(path: Path) -> Path:
    try:
        return path.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        return path


if __name__ == "__main__":
    raise SystemExit(main())
