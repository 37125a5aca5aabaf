"""SR benchmark: every method on every backend, PSNR/SSIM and ms/frame at 1 and 2 threads.

Run: ``python bench/bench_sr.py DATA`` where DATA is the folder of sequences the shipped weights
were trained on (``python/srvo/sr/weights/MODEL_CARD.md``); the test sequences (every fifth,
:func:`srvo.sr.pairs.split_train_val_test`) are the held-out renders. For 320×240 → 704×528 and
192×144 → 704×528, on the same frames in one run: the classical baselines, and each shipped
learned model (fp32 and int8 files) on each installed backend (onnxruntime, OpenVINO), and on
CPUs with native bf16 each fp32 file through OpenVINO's bf16 hint. PSNR and
SSIM come from the run at the largest thread count; ms/frame is the median over
``--timing-frames`` frames at each thread count (one warm-up per size). The issue's targets are
checked as PASS/FAIL lines, as ratios to ``paper`` in the same run: the speed ratios come from
a paired timing at the largest thread count, ``paper`` and the candidate called alternately on
the same frames (each through its fastest backend in the table), so both see the same load on a
shared machine. An int8 or bf16 row counts for ``paper``'s time target only where it loses less
than ``INT8_GATE_DB`` against the fp32 row on the same backend (the export gate). Results go to
``bench/results/NAME.md`` and ``.csv`` (written atomically).
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import io
import os
import shlex
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srvo.machine import cpu_model
from srvo.outputs import atomic_write_text
from srvo.sr.backends import available_backends, cpu_flags, native_bf16
from srvo.sr.infer import (
    LEARNED_METHODS,
    OnnxModel,
    SuperResolver,
    files_for_sizes,
    shipped_files,
)
from srvo.sr.metrics import default_shave, psnr, ssim
from srvo.sr.pairs import (
    HR_SIZE,
    LR_SIZES,
    FramePair,
    find_sequences,
    iter_test_pairs,
    scale_of,
    split_train_val_test,
)

RESULTS = Path(__file__).resolve().parent / "results"
INT8_GATE_DB = 0.05  # an int8 or bf16 row counts only if it loses less PSNR than this
REDUCED = ("int8", "bf16")  # precisions gated against fp32
RT_SPEEDUP = {(320, 240): 60.0, (192, 144): 100.0}  # ≥ this many times less than paper
PAPER_MS = 300.0  # the paper network through the best backend, per frame


@dataclass(frozen=True)
class Entry:
    """One learned model row: label, precision and the file for each LR size it serves."""

    label: str
    precision: str
    files: dict[tuple[int, int], Path]


@dataclass
class Row:
    """One measured row."""

    size: tuple[int, int]
    label: str
    backend: str
    precision: str
    psnr: float
    ssim: float
    ms: dict[int, float]


def shipped_entries() -> list[Entry]:
    """The shipped models, fp32 and int8 where present, each size served by the file
    :func:`srvo.sr.infer.shipped_model` picks."""
    out = []
    for label in LEARNED_METHODS:
        for precision in ("fp32", "int8"):
            found = shipped_files(label, LR_SIZES, HR_SIZE, precision=precision)
            if found:
                out.append(Entry(label, precision, found))
    return out


def paper_file(entries: list[Entry], size: tuple[int, int]) -> Path:
    """The fp32 ``paper`` file that serves ``size``."""
    for entry in entries:
        if entry.label == "paper" and entry.precision == "fp32" and size in entry.files:
            return entry.files[size]
    raise ValueError(f"no paper file for {size}")


def extra_entry(item: str) -> Entry:
    """``LABEL=FILE.onnx[,FILE2.onnx]``: which file serves which size as
    :func:`srvo.sr.infer.files_for_sizes` says."""
    label, sep, files = item.partition("=")
    if not sep:
        raise ValueError(f"--model must be LABEL=FILE.onnx[,FILE.onnx], got {item!r}")
    names = files.split(",")
    int8 = any(OnnxModel(n).info.extra.get("srvo.precision") == "int8-qdq" for n in names)
    found = files_for_sizes(names, LR_SIZES, HR_SIZE)
    return Entry(label, "int8" if int8 else "fp32", found)


def _time(resolver: SuperResolver, frames: list[FramePair]) -> float:
    resolver(frames[0].lr)  # warm-up (and, for OpenVINO, compilation at this shape)
    times = []
    for pair in frames:
        t0 = time.perf_counter()
        resolver(pair.lr)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def paired_ms(
    first: SuperResolver, second: SuperResolver, frames: list[FramePair], rounds: int
) -> tuple[float, float]:
    """Median ms of ``first`` and ``second`` called alternately on the same frames.

    One warm-up call each, then ``rounds`` rounds of ``first(frame)``, ``second(frame)``, so
    both medians come from the same stretch of time (and the same load).
    """
    first(frames[0].lr)
    second(frames[0].lr)
    a, b = [], []
    for k in range(rounds):
        lr = frames[k % len(frames)].lr
        t0 = time.perf_counter()
        first(lr)
        t1 = time.perf_counter()
        second(lr)
        t2 = time.perf_counter()
        a.append(t1 - t0)
        b.append(t2 - t1)
    return 1e3 * statistics.median(a), 1e3 * statistics.median(b)


@dataclass(frozen=True)
class Paired:
    """A paired timing of a candidate against ``paper`` (same frames, alternating calls)."""

    size: tuple[int, int]
    label: str
    precision: str
    backend: str
    paper_backend: str
    paper_ms: float
    ms: float

    @property
    def ratio(self) -> float:
        """How many times less time per frame than ``paper``."""
        return self.paper_ms / self.ms


def measure(
    label: str,
    method: str,
    model: Path | None,
    backend: str,
    precision: str,
    size: tuple[int, int],
    pairs: list[FramePair],
    threads: list[int],
    timing_frames: int,
) -> Row:
    """Scores one method on one backend: quality at ``max(threads)``, time at each count."""
    shave = default_shave(scale_of(size, HR_SIZE))
    ms: dict[int, float] = {}
    ps, ss = [], []
    for n in sorted(threads, reverse=True):
        compute = "bf16" if precision == "bf16" else "fp32"  # int8 is the file itself
        kwargs = {} if method != "onnx" else {"backend": backend, "precision": compute}
        resolver = SuperResolver(method, size=HR_SIZE, model=model, threads=n, **kwargs)
        ms[n] = _time(resolver, pairs[:timing_frames])
        if not ps:
            for pair in pairs:
                out = resolver(pair.lr)
                ps.append(psnr(out, pair.hr, shave=shave))
                ss.append(ssim(out, pair.hr, shave=shave))
    row = Row(size, label, backend, precision, float(np.mean(ps)), float(np.mean(ss)), ms)
    print(f"{size} {label} {backend} {precision}: {row.psnr:.2f} dB {ms}", flush=True)
    return row


def _best(rows: list[Row], size: tuple[int, int], label: str, precision: str) -> Row | None:
    """The fastest backend's row at 2 threads (or the largest count measured)."""
    found = [r for r in rows if r.size == size and r.label == label and r.precision == precision]
    if not found:
        return None
    n = max(found[0].ms)
    return min(found, key=lambda r: r.ms[n])


def _pf(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def _fp32_twin(rows: list[Row], r: Row) -> Row | None:
    """The fp32 row of the same model, size and backend as ``r``."""
    return next(
        (
            q
            for q in rows
            if q.size == r.size
            and q.label == r.label
            and q.backend == r.backend
            and q.precision == "fp32"
        ),
        None,
    )


def gated(rows: list[Row], r: Row) -> bool:
    """Whether ``r`` may stand for its model: fp32, or an int8/bf16 row within the gate."""
    if r.precision not in REDUCED:
        return True
    ref = _fp32_twin(rows, r)
    return ref is not None and ref.psnr - r.psnr < INT8_GATE_DB


def fastest_gated(rows: list[Row], size: tuple[int, int], label: str) -> Row | None:
    """The fastest row of ``label`` at ``size`` over backends and gated precisions."""
    found = [r for r in rows if r.size == size and r.label == label and gated(rows, r)]
    if not found:
        return None
    n = max(found[0].ms)
    return min(found, key=lambda r: r.ms[n])


def checks(rows: list[Row], threads: int, paired: list[Paired]) -> list[str]:
    """The issue's targets as PASS/FAIL lines (ratios to ``paper`` in this run).

    The speed targets use the paired timings where there is one (else the table's rows).
    """
    out = []
    for size in LR_SIZES:
        tag = f"{size[0]}×{size[1]}"
        med = next(
            (r for r in rows if r.size == size and r.label.startswith("switching median + b")), None
        )
        paper = _best(rows, size, "paper", "fp32")
        if paper is None or med is None:
            out.append(f"- {tag}: no paper/median row, no checks")
            continue
        best = fastest_gated(rows, size, "paper") or paper
        out.append(
            f"- {tag}: paper through its best backend ({best.backend} {best.precision}, "
            f"{best.psnr:.2f} dB) {best.ms[threads]:.0f} ms per frame at {threads} threads "
            f"(target ≤ {PAPER_MS:.0f} ms): {_pf(best.ms[threads] <= PAPER_MS)}"
        )
        for label in ("rt", "fast"):
            for precision in ("fp32", *REDUCED):
                r = _best(rows, size, label, precision)
                if r is None:
                    continue
                need = RT_SPEEDUP[size]
                pair = next(
                    (
                        q
                        for q in paired
                        if q.size == size and q.label == label and q.precision == precision
                    ),
                    None,
                )
                if pair is not None:
                    ratio, ms, paper_ms = pair.ratio, pair.ms, pair.paper_ms
                    how = f"paired with paper ({pair.paper_backend})"
                else:
                    ratio, ms, paper_ms = (
                        paper.ms[threads] / r.ms[threads],
                        r.ms[threads],
                        paper.ms[threads],
                    )
                    how = "table rows"
                out.append(
                    f"- {tag}: {label} {precision} ({r.backend}) {r.psnr:.2f} dB vs paper "
                    f"{paper.psnr:.2f} dB (target ≥): {_pf(r.psnr >= paper.psnr)}; "
                    f"{ms:.1f} ms = 1/{ratio:.0f} of paper's {paper_ms:.0f} ms at {threads} "
                    f"threads, {how} (target ≤ 1/{need:.0f}): {_pf(ratio >= need)}"
                )
        for label, need in (("paper", 1.0), ("fast", 2.5), ("rt", 1.0)):
            r = _best(rows, size, label, "fp32")
            if r is not None:
                margin = r.psnr - med.psnr
                out.append(
                    f"- {tag}: {label} beats switching median + bicubic by {margin:+.2f} dB "
                    f"(target ≥ +{need:.1f}): {_pf(margin >= need)}"
                )
        for r in rows:  # int8 files and bf16 runs against the fp32 file on the same backend
            if r.size != size or r.precision not in REDUCED:
                continue
            ref = _fp32_twin(rows, r)
            if ref is not None:
                loss = ref.psnr - r.psnr
                speed = ref.ms[threads] / r.ms[threads]
                out.append(
                    f"- {tag}: {r.label} {r.precision} on {r.backend} loses {loss:+.3f} dB vs fp32 "
                    f"(gate < {INT8_GATE_DB}): {_pf(loss < INT8_GATE_DB)}; {speed:.2f}× the fp32 "
                    "speed"
                )
    return out


def _missing(flags: list[str]) -> str:
    """`` (no VNNI, no AMX here)`` for the accelerating extensions the CPU lacks."""
    groups = {
        "VNNI": {"avx512_vnni", "avx_vnni"},
        "bf16": {"avx512_bf16", "amx_bf16"},
        "AMX": {"amx_bf16", "amx_int8"},
    }
    lacking = [name for name, names in groups.items() if not names & set(flags)]
    return f" (no {', no '.join(lacking)} here)" if lacking else ""


def markdown(rows: list[Row], threads: list[int], note: str) -> str:
    lines = [note, ""]
    for size in LR_SIZES:
        block = [r for r in rows if r.size == size]
        if not block:
            continue
        heads = " | ".join(f"ms @{n}t" for n in threads)
        lines += [
            f"### {size[0]}×{size[1]} → 704×528 ({FRAMES[size]} held-out frames)",
            "",
            f"| method | backend | precision | PSNR (dB) | SSIM | {heads} |",
            "|---|---|---|---|---|" + "---|" * len(threads),
        ]
        for r in block:
            times = " | ".join(f"{r.ms[n]:.1f}" for n in threads)
            cells = f"{r.label} | {r.backend} | {r.precision} | {r.psnr:.2f} | {r.ssim:.4f}"
            lines.append(f"| {cells} | {times} |")
        lines.append("")
    return "\n".join(lines)


FRAMES: dict[tuple[int, int], int] = {}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("data", type=Path, help="folder of sequences (every fifth is test)")
    parser.add_argument("--frames-per-sequence", type=int, default=3)
    parser.add_argument("--timing-frames", type=int, default=3)
    parser.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    parser.add_argument("--backends", default=",".join(available_backends()))
    parser.add_argument(
        "--paired-rounds",
        type=int,
        default=5,
        help="alternating paper/candidate calls per size for the speed targets (0: none)",
    )
    parser.add_argument("--name", default="sr_table1", help="results file stem")
    parser.add_argument(
        "--model", action="append", default=[], metavar="LABEL=FILE.onnx[,FILE]", help="extra rows"
    )
    args = parser.parse_args()
    threads = sorted(int(t) for t in args.threads.split(","))
    backends = [b for b in args.backends.split(",") if b]
    split = split_train_val_test(find_sequences(args.data))
    entries = shipped_entries() + [extra_entry(m) for m in args.model]
    load_before = os.getloadavg()
    t_start = time.perf_counter()
    rows: list[Row] = []
    for size in LR_SIZES:
        pairs = list(
            iter_test_pairs(split.test, size, frames_per_sequence=args.frames_per_sequence)
        )
        FRAMES[size] = len(pairs)
        for method, label in (
            ("bicubic", "bicubic (noisy)"),
            ("median_bicubic", "switching median + bicubic"),
            ("median_lanczos", "switching median + Lanczos"),
        ):
            rows.append(
                measure(label, method, None, "-", "-", size, pairs, threads, args.timing_frames)
            )
        for entry in entries:
            model = entry.files.get(size)
            if model is None:
                continue
            runs = [(backend, entry.precision) for backend in backends]
            if entry.precision == "fp32" and "openvino" in backends and native_bf16():
                runs.append(("openvino", "bf16"))
            for backend, precision in runs:
                rows.append(
                    measure(
                        entry.label,
                        "onnx",
                        model,
                        backend,
                        precision,
                        size,
                        pairs,
                        threads,
                        args.timing_frames,
                    )
                )
    paired: list[Paired] = []
    n = max(threads)
    for size in LR_SIZES:
        paper = _best(rows, size, "paper", "fp32")
        if paper is None or args.paired_rounds < 1:
            continue
        pairs = list(iter_test_pairs(split.test, size, frames_per_sequence=1))
        for entry in entries:
            precisions = [entry.precision] + (["bf16"] if entry.precision == "fp32" else [])
            for precision in precisions:
                cand = _best(rows, size, entry.label, precision)
                if (
                    entry.label not in ("rt", "fast")
                    or cand is None
                    or entry.files.get(size) is None
                ):
                    continue
                first = SuperResolver(
                    "onnx",
                    size=HR_SIZE,
                    model=paper_file(entries, size),
                    threads=n,
                    backend=paper.backend,
                    precision="fp32",
                )
                second = SuperResolver(
                    "onnx",
                    size=HR_SIZE,
                    model=entry.files[size],
                    threads=n,
                    backend=cand.backend,
                    precision="bf16" if precision == "bf16" else "fp32",
                )
                paper_ms, ms = paired_ms(first, second, pairs, args.paired_rounds)
                paired.append(
                    Paired(size, entry.label, precision, cand.backend, paper.backend, paper_ms, ms)
                )
                print(f"paired {size} {entry.label} {precision}: {paper_ms:.1f} / {ms:.1f} ms")
    minutes = (time.perf_counter() - t_start) / 60
    load_after = os.getloadavg()
    flags = sorted(
        {"avx2", "avx512f", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_bf16", "amx_int8"}
        & cpu_flags()
    )
    import onnxruntime

    versions = f"onnxruntime {onnxruntime.__version__}"
    if "openvino" in backends:
        import openvino

        versions += f", OpenVINO {openvino.__version__}"
    note = (
        f"# SR benchmark ({dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')})\n\n"
        f"`python bench/bench_sr.py {shlex.join(sys.argv[1:])}`, one run ({minutes:.1f} min).\n\n"
        f"- CPU: {cpu_model()}, {os.cpu_count()} logical CPUs; flags: {', '.join(flags)}"
        f"{_missing(flags)}; shared with other work: load average "
        f"{load_before[0]:.1f} at the start, {load_after[0]:.1f} at the end, so read timings "
        "as ratios within this run.\n"
        f"- {versions}; no spinning; OpenVINO: latency hint, 1 stream, no pinning.\n"
        f"- Held-out test sequences: {', '.join(p.name for p in split.test)} (validation: "
        f"{', '.join(p.name for p in split.val)}). Paper degradation: antialiased bicubic, "
        "8 bits, 0.4 % salt-and-pepper (`default_rng([0, frame])`).\n"
        "- PSNR/SSIM (Wang 2004) on uint8 outputs, shave ceil(scale), at the largest thread "
        f"count; ms = median wall time of one SuperResolver call (uint8 in, uint8 out) over "
        f"{args.timing_frames} frames after a warm-up."
    )
    text = markdown(rows, threads, note)
    text += f"\n## Targets ({max(threads)} threads, best backend per model)\n\n"
    text += "\n".join(checks(rows, max(threads), paired)) + "\n"
    if paired:
        text += (
            f"\nPaired timings ({n} threads, median of {args.paired_rounds} alternating "
            "rounds over the first frame of each test sequence): "
            + "; ".join(
                f"{q.size[0]}×{q.size[1]} {q.label} {q.precision} ({q.backend}) {q.ms:.1f} ms vs "
                f"paper ({q.paper_backend}) {q.paper_ms:.0f} ms"
                for q in paired
            )
            + ".\n"
        )
    RESULTS.mkdir(exist_ok=True)
    atomic_write_text(RESULTS / f"{args.name}.md", text)
    buffer = io.StringIO(newline="")
    w = csv.writer(buffer)
    w.writerow(
        [
            "lr_size",
            "method",
            "backend",
            "precision",
            "psnr_db",
            "ssim",
            *[f"ms_{n}t" for n in threads],
        ]
    )
    for r in rows:
        w.writerow(
            [
                f"{r.size[0]}x{r.size[1]}",
                r.label,
                r.backend,
                r.precision,
                f"{r.psnr:.4f}",
                f"{r.ssim:.5f}",
                *[f"{r.ms[n]:.2f}" for n in threads],
            ]
        )
    atomic_write_text(RESULTS / f"{args.name}.csv", buffer.getvalue())
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
