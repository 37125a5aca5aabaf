"""The odometry on the renderer's 640x480 frames and on supersampled ones (vo_aliasing.md).

Run: ``python bench/bench_vo_aliasing.py SUITE_ROOT WORK`` after ``make setup``.
``SUITE_ROOT/ideal`` is the ``ideal`` suite of ``bench/bench_vo.py`` (300 frames). For each of
its 640x480 sequences the same scene, seed and path are rendered again at twice the size
(``srvo synth --size 1280x960``) and reduced to 640x480 with the camera model's ``clean``
preset (antialiased bicubic, nothing else: ``srvo degrade --camera clean --noise 0``), into
``WORK``; renders already there are reused. ``srvo vo`` (default preset) runs on both inputs.

Why: the renderer samples each pixel once (textures mip-mapped, geometric edges supersampled),
so fine texture aliases and its filtering changes with distance and angle from frame to frame;
a camera integrates over the pixel. The odometry issue's accuracy target and DSO's reference
figures are on the renderer's own frames. The difference between the two columns is the part
of the error that the renderer, not the odometry, causes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from bench_data import report_header, write_report  # type: ignore[import-not-found]
from bench_vo import inputs  # type: ignore[import-not-found]


def srvo(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "srvo", *args], capture_output=True, text=True, check=False
    )


def supersampled(render: Path, work: Path) -> Path:
    """The 2x render of ``render``'s scene, seed and length, reduced to 640x480 (cached)."""
    synth = json.loads((render / "synth.json").read_text())
    name = render.parent.name
    hi, low = work / name / "hi", work / name / "ss640"
    if not (hi / "groundtruth.txt").exists():
        proc = srvo(
            "synth",
            str(hi),
            "--scene",
            synth["scene"],
            "--seed",
            str(synth["seed"]),
            "--frames",
            str(synth["frames"]),
            "--size",
            f"{2 * synth['width']}x{2 * synth['height']}",
            "--overwrite",
        )
        if proc.returncode != 0:
            raise RuntimeError(f"srvo synth failed for {name}: {proc.stderr.strip()}")
    if not (low / "groundtruth.txt").exists():
        proc = srvo(
            "degrade",
            str(hi),
            str(low),
            "--size",
            f"{synth['width']}x{synth['height']}",
            "--camera",
            "clean",
            "--noise",
            "0",
            "--overwrite",
        )
        if proc.returncode != 0:
            raise RuntimeError(f"srvo degrade failed for {name}: {proc.stderr.strip()}")
    return low


def odometry(folder: Path, out: Path) -> dict[str, object]:
    proc = srvo("vo", str(folder), "--out", str(out), "--json")
    if proc.returncode != 0:
        return {"error": (proc.stderr.strip().splitlines() or ["?"])[-1]}
    summary: dict[str, object] = json.loads(proc.stdout)
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="folder holding the ideal suite (ROOT/ideal)")
    parser.add_argument("work", type=Path, help="folder for the supersampled renders")
    parser.add_argument("--workers", type=int, default=2, help="runs at once (default 2)")
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "vo_aliasing.md"
    )
    parser.add_argument("--note", default=None)
    args = parser.parse_args()

    renders = [f for f in inputs(args.root / "ideal") if f.parent.name.endswith("640x480")]
    if not renders:
        parser.error(f"no 640x480 render in {args.root / 'ideal'}")
    args.work.mkdir(parents=True, exist_ok=True)

    def one(render: Path) -> tuple[str, dict[str, object], dict[str, object]]:
        low = supersampled(render, args.work)
        name = render.parent.name
        raw = odometry(render, args.work / name / "raw_traj.txt")
        ss = odometry(low, args.work / name / "ss_traj.txt")
        print(name, raw.get("ate_percent_of_length"), ss.get("ate_percent_of_length"), flush=True)
        return name, raw, ss

    with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
        rows = list(pool.map(one, renders))

    def pct(s: dict[str, object]) -> float | None:
        v = s.get("ate_percent_of_length")
        return float(v) if isinstance(v, (int, float)) else None

    def cell(s: dict[str, object]) -> str:
        v = pct(s)
        if v is None:
            return f"error: {s.get('error', '?')}"
        full = "" if s.get("tracked") == s.get("frames") else "*"
        return f"{v:.3f}{full}"

    command = "python bench/bench_vo_aliasing.py " + " ".join(sys.argv[1:])
    lines = report_header("Odometry on the renderer's frames and on supersampled frames", command)
    if args.note:
        lines.append(f"- {args.note}")
    lines += [
        "",
        "Default preset, 300 frames, Sim(3) ATE over every frame in % of the path length "
        "(`*`: not every frame tracked). *renderer 640x480*: the `ideal` suite's frames "
        "(`srvo synth --size 640x480`); *supersampled*: the same scene, seed and path rendered "
        "at 1280x960 and reduced to 640x480 by antialiased bicubic (`srvo degrade --camera "
        "clean --noise 0`); the same camera intrinsics.",
        "",
        "| run | renderer 640x480 | supersampled | ratio |",
        "|---|---|---|---|",
    ]
    for name, raw, ss in rows:
        a, b = pct(raw), pct(ss)
        ratio = f"{b / a:.2f}" if a and b else "–"
        lines.append(f"| {name} | {cell(raw)} | {cell(ss)} | {ratio} |")
    lines += ["", "| input | median | mean | worst |", "|---|---|---|---|"]
    for label, col in (("renderer 640x480", 1), ("supersampled", 2)):
        values = [v for v in (pct(r[col]) for r in rows) if v is not None]
        if values:
            lines.append(
                f"| {label} | {statistics.median(values):.3f} | {statistics.mean(values):.3f} "
                f"| {max(values):.3f} |"
            )
    write_report(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
