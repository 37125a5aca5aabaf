"""Odometry benchmark: ``srvo vo`` on the ``ideal`` and ``paper`` suites, to bench/results/vo.md.

Run: ``python bench/bench_vo.py SUITE_ROOT`` after ``make setup``. ``SUITE_ROOT`` is built
(``srvo suite ideal|paper``) when missing; ``--frames N`` shortens every sequence (the issue's
targets are for 300). Per run: frames tracked, keyframes, Sim(3) ATE (mm and % of the path
length), RPE (1 frame, after the Sim(3) alignment: a monocular scale is arbitrary), fps (wall
clock, tracking and mapping) and the peak RSS of the run, measured in a child process so that
runs do not share memory.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from pathlib import Path

from bench_data import report_header  # type: ignore[import-not-found]

CHILD = r"""
import json, resource, sys
import numpy as np
from srvo.data import Sequence
from srvo.eval import rpe
from srvo.vo import run_odometry
run = run_odometry(sys.argv[1], preset=sys.argv[2])
s = dict(run.summary)
gt = Sequence(sys.argv[1]).groundtruth
if gt is not None and len(run.trajectory) > 2:
    try:
        s["rpe_trans_m"] = float(
            rpe(gt, run.trajectory, delta_frames=1, align_method="sim3").trans.rmse
        )
    except Exception as error:  # reported, not hidden
        s["rpe_error"] = str(error)
s["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(s))
"""


def run_one(folder: Path, preset: str) -> dict[str, object]:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(folder), preset],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        return {"sequence": str(folder), "error": proc.stderr.strip().splitlines()[-1:]}
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def inputs(root: Path) -> list[Path]:
    """The input folders of a suite: its recorded inputs, or the clean renders (``ideal``)."""
    manifest = json.loads((root / "manifest.json").read_text())
    out: list[Path] = []
    for seq in manifest["sequences"]:
        recorded = seq.get("inputs") or []
        if recorded:
            out += [root / inp["path"] for inp in recorded]
        else:
            out.append(root / seq["groundtruth"])
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="folder holding the suites (built when missing)")
    parser.add_argument("--suite", choices=("ideal", "paper"), action="append", default=None)
    parser.add_argument("--frames", type=int, default=None, help="override sequence length")
    parser.add_argument("--preset", choices=("default", "fast"), default="default")
    parser.add_argument("--out", type=Path, default=Path("bench/results/vo.md"))
    args = parser.parse_args()
    suites = args.suite or ["ideal", "paper"]
    rows: list[dict[str, object]] = []
    for suite in suites:
        root = args.root / suite
        if not (root / "manifest.json").exists():
            cmd = ["srvo", "suite", suite, str(root)]
            if args.frames:
                cmd += ["--frames", str(args.frames)]
            subprocess.run(cmd, check=True)
        for folder in inputs(root):
            r = run_one(folder, args.preset)
            r["suite"] = suite
            rows.append(r)
            print(json.dumps(r), flush=True)
    cmd = f"python bench/bench_vo.py {args.root} " + " ".join(
        [f"--suite {s}" for s in suites]
        + ([f"--frames {args.frames}"] if args.frames else [])
        + [f"--preset {args.preset}"]
    )
    lines = report_header("Odometry benchmark (srvo vo)", cmd)
    lines += [
        "",
        "| suite | input | frames | tracked | lost | keyframes | ATE mm | ATE % length | "
        "RPE mm | fps | peak RSS MB |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def f(v: object, scale: float = 1.0, digits: int = 2) -> str:
        return f"{float(v) * scale:.{digits}f}" if isinstance(v, (int, float)) else "—"

    for r in rows:
        name = Path(str(r.get("sequence", "?")))
        label = f"{name.parent.name}/{name.name}"
        if "error" in r:
            lines.append(f"| {r['suite']} | {label} | error: {r['error']} |||||||||")
            continue
        lines.append(
            f"| {r['suite']} | {label} | {r['frames']} | {r['tracked']} | {r['lost']} | "
            f"{r['keyframes']} | {f(r.get('ate_sim3_m'), 1000, 1)} | "
            f"{f(r.get('ate_percent_of_length'), 1, 3)} | {f(r.get('rpe_trans_m'), 1000, 2)} | "
            f"{f(r.get('fps'), 1, 1)} | {f(r.get('peak_rss_mb'), 1, 0)} |"
        )
    lines.append("")
    lines.append(
        f"Peak RSS of this driver: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f}"
        " MB. fps counts the engine's tracking and mapping and the frame reading, wall clock."
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
