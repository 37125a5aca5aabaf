"""Odometry engine speed: frames/s of ``srvo.Odometry`` over preloaded frames, per preset and
thread count, to bench/results/vo_speed.md.

Run: ``python bench/bench_vo_speed.py SEQ`` (a sequence folder, e.g. ``srvo synth --scene room
--seed 1 --frames 300 --size 640x480 out/room``). Frames are read and rectified first, so only
the engine's tracking and mapping are timed (wall clock). Each configuration runs in a fresh
process, because rayon sizes its pool once per process from ``RAYON_NUM_THREADS``; the
trajectories of all thread counts are compared byte for byte (the engine promises the same
output for any thread count).

``--baseline DIR`` also runs every configuration with another build of the package first on
``PYTHONPATH`` (e.g. the ``python/`` folder of an older checkout with its extension built), in
alternation with this one, and reports the ratio: our machines are noisy, so speed-ups are
stated against a baseline measured in the same run.

``--tracking-bench`` runs the front end's criterion bench (``cargo bench -p vo-core --bench
track -- track_640x480_2000_points``) before and after the timings and states the odometry
issue's speed targets scaled by it, as the issue asks where DSO is not built beside us: the
default preset ≥ 60 frames/s on a machine where that bench takes 0.95 ms (1.8× DSO's default
preset), the fast preset ≥ 4× DSO's default (133 frames/s there). The machine's speed drifts
by up to 2× within an hour, so the bench and the timings must come from the same minutes.
``--rounds N`` repeats every configuration N times (alternating with the baseline) and
reports the median.

``--long SEQ`` also tracks a long sequence (e.g. 3000 frames) with the default preset and
compares the engine's mean time per frame over its first and last 300 frames (the odometry
issue: per-frame time must not grow with sequence length), ``--rounds`` times, with every bin
of 300 frames in between. Wall clock on our hosts moves by ±20 % within minutes, more than any
growth it is meant to show, so ``--long-instructions`` also counts the engine's instructions
over those two bins under callgrind (``valgrind`` installed; about half an hour for 3000
frames), keyframes and other frames apart.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_data import report_header, write_report  # type: ignore[import-not-found]

CHILD = r"""
import hashlib, json, sys, time
from srvo.data import Sequence
from srvo._srvo import Odometry
seq = Sequence(sys.argv[1])
n = min(len(seq), int(sys.argv[3]))
frames = [seq.rectified(i) for i in range(n)]
stamps, exposures = seq.timestamps_secs, seq.exposures_ms
odo = Odometry(seq.rectifier.output, sys.argv[2])
keyframes = 0
start = time.perf_counter()
for i in range(n):
    e = None if exposures is None else float(exposures[i])
    keyframes += odo.track(frames[i], float(stamps[i]), e).is_keyframe
wall = time.perf_counter() - start
_, _, poses = odo.trajectory()
print(json.dumps({"frames": n, "keyframes": keyframes, "fps": n / wall,
                  "digest": hashlib.sha256(poses.tobytes()).hexdigest()[:16]}))
"""


LONG_CHILD = r"""
import json, sys
import numpy as np
from srvo.data import Sequence
from srvo._srvo import Odometry
seq = Sequence(sys.argv[1])
odo = Odometry(seq.rectifier.output, "default")
stamps, exposures = seq.timestamps_secs, seq.exposures_ms
ms, keyframe = [], []
for i in range(len(seq)):
    e = None if exposures is None else float(exposures[i])
    r = odo.track(seq.rectified(i), float(stamps[i]), e)
    ms.append(r.milliseconds)
    keyframe.append(r.is_keyframe)
print(json.dumps({"ms": ms, "keyframe": keyframe,
                  "tracked": sum(s == "tracking" for s in odo.statuses()),
                  "segments": len(set(odo.trajectory_segments()))}))
"""


LONG_IR_CHILD = r"""
import json, os, subprocess, sys
from srvo.data import Sequence
from srvo._srvo import Odometry
seq = Sequence(sys.argv[1])
n, B = len(seq), int(sys.argv[2])
pid = str(os.getpid())
def callgrind(*args):
    subprocess.run(["callgrind_control", *args, pid], check=True, capture_output=True)
bins = set(range(B)) | set(range(n - B, n))
frames = {i: seq.rectified(i) for i in sorted(bins)}
odo = Odometry(seq.rectifier.output, "default")
stamps, exposures = seq.timestamps_secs, seq.exposures_ms
keyframe = []
for i in range(n):
    if i in (0, n - B):
        callgrind("-z")
        callgrind("-i", "on")
    e = None if exposures is None else float(exposures[i])
    r = odo.track(frames[i] if i in frames else seq.rectified(i), float(stamps[i]), e)
    keyframe.append(r.is_keyframe)
    if i in bins:
        callgrind("-d")
    if i in (B - 1, n - 1):
        callgrind("-i", "off")
print(json.dumps({"keyframe": keyframe, "frames": n,
                  "tracked": sum(s == "tracking" for s in odo.statuses())}))
"""


def run(
    seq: Path, preset: str, threads: int, frames: int, pythonpath: Path | None = None
) -> dict[str, object]:
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(seq), preset, str(frames)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


#: The odometry issue's reference point: frames/s wanted where the tracking bench takes 0.95 ms.
TARGET_AT_REFERENCE = {"default": 60.0, "fast": 4 * 60.0 / 1.8}
REFERENCE_BENCH_MS = 0.95


def tracking_bench_ms() -> float:
    """Median time of the criterion tracking bench, milliseconds."""
    proc = subprocess.run(
        [
            "cargo",
            "bench",
            "-p",
            "vo-core",
            "--bench",
            "track",
            "--",
            "track_640x480_2000_points",
            "--warm-up-time",
            "2",
            "--measurement-time",
            "5",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    found = re.search(r"time:\s+\[\S+ \S+ (\S+) (\S+) \S+ \S+\]", proc.stdout)
    if found is None:
        raise RuntimeError(f"no criterion time in the bench output:\n{proc.stdout[-2000:]}")
    value, unit = float(found.group(1)), found.group(2)
    scale = {"ns": 1e-6, "µs": 1e-3, "us": 1e-3, "ms": 1.0, "s": 1e3}[unit]
    return value * scale


LONG_BIN = 300
# Keyframes the default preset's window holds (`OdometryConfig::max_keyframes`).
WINDOW_KEYFRAMES = 7


def kind_means(values: list[float], keyframe: list[bool]) -> tuple[float, float, float]:
    """Mean of ``values`` over all frames, over the keyframes and over the other frames (0 for
    a kind with no frame)."""
    kf = [v for v, k in zip(values, keyframe, strict=True) if k]
    other = [v for v, k in zip(values, keyframe, strict=True) if not k]
    return sum(values) / len(values), sum(kf) / max(len(kf), 1), sum(other) / max(len(other), 1)


def long_sequence_lines(seq: Path, rounds: int) -> list[str]:
    """The long-sequence check: ``rounds`` runs of ``seq`` (default preset, 2 threads), the
    engine's mean time per frame in every bin of ``LONG_BIN`` frames, and the verdict on the
    median over rounds of last bin / first bin.

    One run's ratio is the host's noise as much as the engine's (±20 % within minutes here), so
    the bins in between are shown too: growth would be a trend through them, noise is not. A
    keyframe costs several tracked frames, so the keyframes per bin and the mean of each kind
    of frame are given beside the mean."""
    runs = []
    for _ in range(rounds):
        proc = subprocess.run(
            [sys.executable, "-c", LONG_CHILD, str(seq)],
            env=dict(os.environ, RAYON_NUM_THREADS="2"),
            capture_output=True,
            text=True,
            check=True,
        )
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    n = len(runs[0]["ms"])
    starts = list(range(0, n - LONG_BIN + 1, LONG_BIN))
    lines = [
        "",
        f"Long sequence `{seq}` ({n} frames, default preset, 2 threads, {rounds} run(s); "
        f"{runs[0]['tracked']} tracked, {runs[0]['segments']} segment(s)). Engine time per "
        f"frame in bins of {LONG_BIN} frames, median over the runs:",
        "",
        "| frames | keyframes | mean ms | keyframe ms | other frame ms |",
        "|---|---|---|---|---|",
    ]
    ratios = []
    for run_ in runs:
        ms = run_["ms"]
        ratios.append((sum(ms[-LONG_BIN:]) / LONG_BIN) / (sum(ms[:LONG_BIN]) / LONG_BIN))
    for b in starts:
        cells: list[list[float]] = [[], [], []]
        keyframes = sum(runs[0]["keyframe"][b : b + LONG_BIN])
        for run_ in runs:
            means = kind_means(run_["ms"][b : b + LONG_BIN], run_["keyframe"][b : b + LONG_BIN])
            for cell, m in zip(cells, means, strict=True):
                cell.append(m)
        mean, kf_mean, other_mean = (statistics.median(c) for c in cells)
        lines.append(
            f"| {b}–{b + LONG_BIN - 1} | {keyframes} | {mean:.2f} | {kf_mean:.2f} | "
            f"{other_mean:.2f} |"
        )
    ratio = statistics.median(ratios)
    lines += [
        "",
        f"Last {LONG_BIN} frames over the first {LONG_BIN}, per run: "
        + ", ".join(f"{r:.2f}×" for r in ratios)
        + f"; median {ratio:.2f}× (target: no slower): {'PASS' if ratio <= 1.0 else 'FAIL'}",
    ]
    return lines


def long_instruction_lines(seq: Path, csv_path: Path | None = None) -> list[str]:
    """The long-sequence check in instructions, which the host's load does not move: ``seq``
    tracked once under callgrind (default preset, one thread), instrumented only over its first
    and last ``LONG_BIN`` frames and dumped after each of them, so every frame's count is known
    and keyframes and other frames are compared separately (a bin's mean moves with its number
    of keyframes, which the scene decides). Each count includes the same small, constant
    overhead of the Python loop and the dump request."""
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(
            [
                "valgrind",
                "--tool=callgrind",
                "--instr-atstart=no",
                f"--callgrind-out-file={tmp}/cg.%p",
                sys.executable,
                "-c",
                LONG_IR_CHILD,
                str(seq),
                str(LONG_BIN),
            ],
            env=dict(os.environ, RAYON_NUM_THREADS="1"),
            capture_output=True,
            text=True,
            check=True,
        )
        run_ = json.loads(proc.stdout.strip().splitlines()[-1])
        dumps = sorted(
            (p for p in Path(tmp).iterdir() if re.fullmatch(r"cg\.\d+\.\d+", p.name)),
            key=lambda p: int(p.name.rsplit(".", 1)[1]),
        )
        counts = []
        for dump in dumps:
            found = re.search(r"^totals: (\d+)", dump.read_text(), re.MULTILINE)
            counts.append(int(found.group(1)) if found else 0)
    n = int(run_["frames"])
    if len(counts) != 2 * LONG_BIN:
        raise RuntimeError(f"expected {2 * LONG_BIN} callgrind dumps, found {len(counts)}")
    frames = [*range(LONG_BIN), *range(n - LONG_BIN, n)]
    count_of = dict(zip(frames, counts, strict=True))
    keyframe_of = {i: bool(run_["keyframe"][i]) for i in frames}
    lines = instruction_summary(count_of, keyframe_of, n, int(run_["tracked"]))
    if csv_path is not None:
        rows = ["frame,keyframe,instructions"]
        rows += [f"{i},{int(keyframe_of[i])},{c}" for i, c in count_of.items()]
        write_report(csv_path, rows)
        lines.append(f"Per-frame counts: `{csv_path}`.")
    return lines


def instruction_summary(
    count_of: dict[int, int], keyframe_of: dict[int, bool], n: int, tracked: int
) -> list[str]:
    """The report of :func:`long_instruction_lines` from each instrumented frame's count and
    keyframe flag (the first and last ``LONG_BIN`` frames of ``n``).

    The verdict is the issue's line: the last ``LONG_BIN`` frames' mean against the first's.
    Keyframes and other frames are also compared apart, from the keyframe that first finds
    the window full on (the first keyframes optimise smaller windows and the first frames
    initialise), to show how much of a difference the scene's content makes."""
    kf = keyframe_of
    keyframe_indices = [i for i in range(LONG_BIN) if kf[i]]
    full_from = keyframe_indices[min(WINDOW_KEYFRAMES, len(keyframe_indices) - 1)]
    if full_from >= LONG_BIN - 1:
        raise RuntimeError(f"the window did not fill within the first {LONG_BIN} frames")
    spans = {
        f"0–{LONG_BIN - 1}": range(LONG_BIN),
        f"{full_from}–{LONG_BIN - 1} (window full)": range(full_from, LONG_BIN),
        f"{n - LONG_BIN}–{n - 1}": range(n - LONG_BIN, n),
    }
    means: dict[str, tuple[float, float, float]] = {}
    lines = [
        "",
        f"Long sequence in instructions (callgrind, one thread, one run; {tracked} of "
        f"{n} frames tracked). Mean instructions per frame (M):",
        "",
        "| frames | keyframes | all frames | keyframes | other frames |",
        "|---|---|---|---|---|",
    ]
    for name, span in spans.items():
        means[name] = kind_means([count_of[i] for i in span], [kf[i] for i in span])
        lines.append(
            f"| {name} | {sum(kf[i] for i in span)} | {means[name][0] / 1e6:.1f} | "
            f"{means[name][1] / 1e6:.1f} | {means[name][2] / 1e6:.1f} |"
        )
    first, full, last = means.values()
    literal = [b / a for a, b in zip(first, last, strict=True)]
    steady = [b / a for a, b in zip(full, last, strict=True)]
    lines += [
        "",
        f"Last {LONG_BIN} frames over the first {LONG_BIN}: {literal[0]:.3f}× "
        f"(target: no slower): {'PASS' if literal[0] <= 1.0 else 'FAIL'}. By kind of frame: "
        f"keyframes {literal[1]:.3f}×, other frames {literal[2]:.3f}×; against frames "
        f"{full_from}–{LONG_BIN - 1} (the window full): keyframes {steady[1]:.3f}×, other "
        f"frames {steady[2]:.3f}×.",
    ]
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--out", type=Path, default=Path("bench/results/vo_speed.md"))
    parser.add_argument(
        "--baseline",
        type=Path,
        help="python/ folder of another build, timed alternately with this one",
    )
    parser.add_argument("--rounds", type=int, default=1, help="repeats per configuration")
    parser.add_argument("--long", type=Path, help="a long sequence: first vs last 300 frames")
    parser.add_argument(
        "--long-instructions",
        action="store_true",
        help="also count the long sequence's instructions under callgrind (about 30 min)",
    )
    parser.add_argument(
        "--tracking-bench",
        action="store_true",
        help="run the criterion tracking bench before and after; state the scaled targets",
    )
    args = parser.parse_args()
    if args.long_instructions:
        if args.long is None:
            parser.error("--long-instructions needs --long SEQ")
        missing = [t for t in ("valgrind", "callgrind_control") if shutil.which(t) is None]
        if missing:
            parser.error(f"--long-instructions needs {' and '.join(missing)} on PATH")
    command = (
        f"python bench/bench_vo_speed.py {args.sequence} --frames {args.frames} "
        f"--threads {' '.join(map(str, args.threads))}"
    )
    if args.baseline is not None:
        command += f" --baseline {args.baseline}"
    if args.rounds != 1:
        command += f" --rounds {args.rounds}"
    if args.tracking_bench:
        command += " --tracking-bench"
    if args.long is not None:
        command += f" --long {args.long}"
    if args.long_instructions:
        command += " --long-instructions"
    bench_before = tracking_bench_ms() if args.tracking_bench else None
    lines = report_header("Odometry engine speed (srvo.Odometry, frames preloaded)", command)
    lines += [
        f"- load average at start: {os.getloadavg()[0]:.2f}",
        "",
        "| preset | threads | frames | keyframes | frames/s | baseline frames/s | ratio "
        "| trajectory digest | baseline digest |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    digests: dict[str, set[str]] = {}
    best: dict[str, float] = {}
    for preset in ("default", "fast"):
        for threads in args.threads:
            bases, ours = [], []
            for _ in range(args.rounds):
                if args.baseline is not None:
                    bases.append(run(args.sequence, preset, threads, args.frames, args.baseline))
                ours.append(run(args.sequence, preset, threads, args.frames))
            r = ours[0]
            for o in ours:
                digests.setdefault(preset, set()).add(str(o["digest"]))
            fps = statistics.median(float(o["fps"]) for o in ours)  # type: ignore[arg-type]
            best[preset] = max(best.get(preset, 0.0), fps)
            cells = ["–", "–", "–"]  # baseline frames/s, ratio, baseline digest
            if bases:
                base_fps = statistics.median(float(b["fps"]) for b in bases)  # type: ignore[arg-type]
                cells = [f"{base_fps:.1f}", f"{fps / base_fps:.2f}×", f"`{bases[0]['digest']}`"]
            lines.append(
                f"| {preset} | {threads} | {r['frames']} | {r['keyframes']} | {fps:.1f} | "
                f"{cells[0]} | {cells[1]} | `{r['digest']}` | {cells[2]} |"
            )
            print(lines[-1], flush=True)
    same = all(len(d) == 1 for d in digests.values())
    lines += [
        "",
        f"Same trajectory bytes for every thread count: {'yes' if same else 'NO'}.",
        f"- load average at end: {os.getloadavg()[0]:.2f}",
    ]
    if bench_before is not None:
        bench_after = tracking_bench_ms()
        bench = max(bench_before, bench_after)
        lines += [
            "",
            f"Tracking bench (`track_640x480_2000_points`): {bench_before:.3f} ms before, "
            f"{bench_after:.3f} ms after the timings; the targets below scale by the slower "
            f"({bench:.3f} ms) against the issue's {REFERENCE_BENCH_MS} ms.",
            "",
        ]
        for preset, at_reference in TARGET_AT_REFERENCE.items():
            target = at_reference * REFERENCE_BENCH_MS / bench
            got = best.get(preset, 0.0)
            verdict = "PASS" if got >= target else "FAIL"
            lines.append(
                f"- {preset}: {got:.1f} frames/s at the best thread count "
                f"(target ≥ {target:.1f}): {verdict}"
            )
    if args.long is not None:
        lines += long_sequence_lines(args.long, args.rounds)
        if args.long_instructions:
            lines += long_instruction_lines(
                args.long, args.out.with_name("vo_speed_long_instructions.csv")
            )
    write_report(args.out, lines)
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
