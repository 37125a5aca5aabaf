"""Pipeline benchmarks: memory stays flat with sequence length, and SR + odometry fps.

Run: ``python bench/bench_pipeline.py [--long 3000 --short 300]`` (after ``make setup``).

1. Memory: ``srvo run`` on a ``--short`` and a ``--long`` frame 320×240 render (degraded on the
   fly to 320×240 with 0.4 % salt-and-pepper, odometry on the LR frames), each in a fresh
   process; peak RSS (``ru_maxrss`` of the child) of each. Target (issue 11): the long run's peak
   is at most the short run's plus 10 %.
2. Speed: ``srvo run`` 320×240 → 704×528 with each ``--sr`` model (fast, rt), each
   ``--sr-threads`` and each ``--sr-workers`` count, end-to-end fps (wall clock), SR alone,
   odometry alone. Target ≥ 15 frames/s on a 2-core machine (the paper: 18 on a GPU).

Writes ``bench/results/pipeline.md`` with the CPU model and the date.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import tempfile
from pathlib import Path

from srvo.machine import cli_peak_rss, cpu_model

RESULTS = Path(__file__).resolve().parent / "results"


def peak_of(argv: list[str]) -> tuple[dict[str, object], float]:
    """Runs ``srvo run ARGV --json`` in a fresh process; its summary and peak RSS (MiB)."""
    text, mib = cli_peak_rss(["run", *argv, "--json", "--no-plot"])
    return json.loads(text)["run"], mib


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", type=int, default=300)
    parser.add_argument("--long", type=int, default=3000)
    parser.add_argument("--speed-frames", type=int, default=60)
    parser.add_argument("--sr", nargs="+", default=["fast", "rt"], help="learned SR models to time")
    parser.add_argument(
        "--sr-threads",
        type=int,
        nargs="+",
        default=[1],
        help="SR inference threads to time (srvo run --sr-threads); the odometry keeps its own",
    )
    parser.add_argument(
        "--sr-workers",
        type=int,
        nargs="+",
        default=[1],
        help="SR workers to time (srvo run --sr-workers: frames super-resolved at once, each "
        "on its own session with --sr-threads threads)",
    )
    args = parser.parse_args()
    from srvo.data.synth import SynthConfig, synthesize

    lines = [
        "# Pipeline benchmarks",
        "",
        f"{dt.date.today().isoformat()}, {cpu_model()}, {os.cpu_count()} logical CPUs, "
        f"Linux {platform.release()}; "
        "`python bench/bench_pipeline.py "
        f"--short {args.short} --long {args.long} --speed-frames {args.speed_frames} "
        f"--sr {' '.join(args.sr)} --sr-threads {' '.join(map(str, args.sr_threads))} "
        f"--sr-workers {' '.join(map(str, args.sr_workers))}`. "
        f"Load average at the start: {os.getloadavg()[0]:.2f} (2 cores; above about 0.3 "
        "something else was running).",
        "",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        long_seq = root / "long"
        synthesize(long_seq, SynthConfig(frames=args.long, width=320, height=240, scene="room"))
        degrade = ["--degrade", "320x240", "--noise", "0.004"]
        rows = []
        for frames in (args.short, args.long):
            out = root / f"run{frames}"
            argv = [str(long_seq), "--out", str(out), "--max-frames", str(frames), *degrade]
            summary, peak = peak_of(argv)
            rows.append((frames, peak, summary))
        (n0, p0, _), (n1, p1, _) = rows
        verdict = "PASS" if p1 <= 1.10 * p0 else "FAIL"
        lines += [
            "## Memory: peak RSS against sequence length",
            "",
            "320×240 render, degraded on the fly (0.4 % salt-and-pepper), odometry on the LR "
            "frames, each run in a fresh process.",
            "",
            "| frames | peak RSS (MiB) | tracked | fps end to end |",
            "|---|---|---|---|",
        ]
        for frames, peak, s in rows:
            lines.append(
                f"| {frames} | {peak:.0f} | {s['tracked']}/{s['frames']} | "
                f"{float(s['fps_end_to_end']):.1f} |"
            )
        lines += [
            "",
            f"{n1} frames: {p1:.0f} MiB = {100 * (p1 / p0 - 1):+.1f} % of the {n0}-frame run "
            f"(target ≤ +10 %): {verdict}",
            "",
        ]
        hr = root / "hr"
        synthesize(hr, SynthConfig(frames=args.speed_frames, width=704, height=528, scene="room"))
        cases = [(m, t, w) for m in args.sr for t in args.sr_threads for w in args.sr_workers]
        for method, threads, workers in cases:
            out = str(root / f"{method}{threads}x{workers}")
            sr = ["--sr", method, "--sr-threads", str(threads), "--sr-workers", str(workers)]
            summary, _ = peak_of([str(hr), "--out", out, *degrade, *sr])
            fps = float(summary["fps_end_to_end"])  # type: ignore[arg-type]
            model = Path(str(summary.get("sr_model"))).name
            each = f"{threads} inference thread{'s' if threads > 1 else ''}"
            if workers > 1:
                each = f"{workers} workers, each with its own session of {each}"
            lines += [
                f"## Speed: 320×240 → 704×528 with the {method} model, {threads} SR thread"
                + ("s" if threads > 1 else "")
                + (f", {workers} SR workers" if workers > 1 else ""),
                "",
                f"{args.speed_frames} frames of a 704×528 render degraded on the fly to 320×240 "
                f"(0.4 % salt-and-pepper), {method} SR (`{model}` on {summary['sr_backend']}, "
                f"{each}) and odometry (its own threads, one per core) overlapping on the same "
                "cores.",
                "",
                f"- end to end: {fps:.2f} frames/s "
                f"(target ≥ 15: {'PASS' if fps >= 15 else 'FAIL'})",
                f"- tracked: {summary['tracked']}/{summary['frames']}",
                f"- SR alone: {float(summary['fps_sr']):.2f} frames/s "  # type: ignore[arg-type]
                f"({float(summary['sr_ms_mean']):.0f} ms/frame)"  # type: ignore[arg-type]
                + (f" per worker, {workers} workers at once" if workers > 1 else ""),
                f"- odometry alone: {float(summary['fps_odometry']):.2f} frames/s "  # type: ignore[arg-type]
                f"({float(summary['vo_ms_mean']):.0f} ms/frame)",  # type: ignore[arg-type]
                "",
            ]
    text = "\n".join(lines)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "pipeline.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
