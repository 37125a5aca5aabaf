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
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from bench_data import report_header  # type: ignore[import-not-found]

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
    args = parser.parse_args()
    command = (
        f"python bench/bench_vo_speed.py {args.sequence} --frames {args.frames} "
        f"--threads {' '.join(map(str, args.threads))}"
    )
    if args.baseline is not None:
        command += f" --baseline {args.baseline}"
    lines = report_header("Odometry engine speed (srvo.Odometry, frames preloaded)", command)
    lines += [
        f"- load average at start: {os.getloadavg()[0]:.2f}",
        "",
        "| preset | threads | frames | keyframes | frames/s | baseline frames/s | ratio "
        "| trajectory digest | baseline digest |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    digests: dict[str, set[str]] = {}
    for preset in ("default", "fast"):
        for threads in args.threads:
            base = (
                None
                if args.baseline is None
                else run(args.sequence, preset, threads, args.frames, args.baseline)
            )
            r = run(args.sequence, preset, threads, args.frames)
            digests.setdefault(preset, set()).add(str(r["digest"]))
            fps = float(r["fps"])  # type: ignore[arg-type]
            cells = ["–", "–", "–"]  # baseline frames/s, ratio, baseline digest
            if base is not None:
                base_fps = float(base["fps"])  # type: ignore[arg-type]
                cells = [f"{base_fps:.1f}", f"{fps / base_fps:.2f}×", f"`{base['digest']}`"]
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
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(args.out)
    print(f"wrote {args.out}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
