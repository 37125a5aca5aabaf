"""Data-layer benchmarks: renderer and degradation throughput, written to bench/results/.

Run: ``python bench/bench_data.py`` (after ``make setup``). Each case reports the median of
repeated runs on this machine; the renderer is compared with the 20 frames/s target at 640×480
and the degradation with the time to read the frame it degrades (the I/O baseline in the same
process), so noisy machines still give a meaningful ratio.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from srvo._srvo import Renderer, Scene
from srvo.data.camera_model import CameraModel, FrameContext, preset
from srvo.data.camera_path import path_for_scene
from srvo.data.degrade import plan_resize
from srvo.data.scene import build_scene
from srvo.data.sequence import Sequence
from srvo.data.synth import SynthConfig, make_camera, synthesize
from srvo.machine import cpu_model
from srvo.outputs import atomic_write_text

RESULTS = Path(__file__).resolve().parent / "results"


def median_secs(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def render_secs(renderer: Renderer, scene: Scene, poses: list[np.ndarray], repeats: int) -> float:
    """Median time of one render, cycling through ``poses``."""
    times = []
    for k in range(repeats + 1):
        start = time.perf_counter()
        renderer.render(scene, poses[k % len(poses)])
        times.append(time.perf_counter() - start)
    return statistics.median(times[1:])  # the first is a warm-up


def machine() -> str:
    cpu = cpu_model()
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def utc_stamp() -> str:
    """Now, to the minute, in UTC."""
    return dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


def report_header(title: str, command: str) -> list[str]:
    """The first lines of a results file: title, date, machine and the command that made it."""
    return [
        f"# {title}",
        "",
        f"- date: {utc_stamp()}",
        f"- machine: {machine()}",
        f"- command: `{command}`",
    ]


def write_report(path: Path, lines: list[str]) -> None:
    """Writes a results file's ``lines`` to ``path`` atomically (its folder made if missing)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, "\n".join(lines) + "\n")
    print(f"wrote {path}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument(
        "--frames", type=int, default=60, help="frames for the end-to-end synth run"
    )
    args = parser.parse_args()
    rows: list[dict[str, object]] = []

    for scene_name in ("room", "corridor", "open"):
        for w, h in ((640, 480), (704, 528), (1280, 1024)):
            spec = build_scene(scene_name, 0)
            scene, path = spec.compile(), path_for_scene(spec, 0)
            renderer = Renderer(make_camera("pinhole", w, h).camera)
            poses = [path.world_from_camera(0.1 * k) for k in range(8)]
            secs = render_secs(renderer, scene, poses, args.repeats)
            rows.append({"case": f"render {scene_name} {w}x{h}", "ms": 1e3 * secs, "fps": 1 / secs})

    with tempfile.TemporaryDirectory() as tmp:
        seq_path = Path(tmp) / "room"
        summary = synthesize(seq_path, SynthConfig(frames=args.frames, width=640, height=480))
        rows.append(
            {
                "case": f"synth to disk room 640x480 ({args.frames} frames, png + depth + gt)",
                "ms": 1e3 * summary.seconds / args.frames,
                "fps": args.frames / summary.seconds,
            }
        )
        hr_path = Path(tmp) / "hr"
        synthesize(hr_path, SynthConfig(frames=10, width=1280, height=1024))
        seq = Sequence(hr_path)
        read = median_secs(lambda: seq.frame(3), args.repeats)
        rows.append(
            {"case": "read 1280x1024 png frame (baseline)", "ms": 1e3 * read, "fps": 1 / read}
        )
        raw = seq.frame(3)
        for w, h in ((704, 528), (320, 240), (192, 144)):
            model = CameraModel(preset("paper"), plan_resize(1280, 1024, w, h), seed=0)
            secs = median_secs(lambda m=model: m.apply(raw, FrameContext(0, 0.0)), args.repeats)
            rows.append(
                {
                    "case": f"degrade 1280x1024 -> {w}x{h} + 0.4% S&P",
                    "ms": 1e3 * secs,
                    "fps": 1 / secs,
                    "vs_read": secs / read,
                }
            )

    command = f"python bench/bench_data.py --repeats {args.repeats} --frames {args.frames}"
    lines = [
        *report_header("Data-layer benchmarks", command),
        "- target: renderer ≥ 20 frames/s at 640x480 (≤ 50 ms/frame)",
        "",
        "| case | ms/frame | frames/s | ratio to png read |",
        "|---|---:|---:|---:|",
    ]
    for r in rows:
        ratio = f"{r['vs_read']:.2f}" if "vs_read" in r else ""
        lines.append(f"| {r['case']} | {r['ms']:.2f} | {r['fps']:.1f} | {ratio} |")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "data_benchmarks.md").write_text("\n".join(lines) + "\n")
    (RESULTS / "data_benchmarks.json").write_text(
        json.dumps({"date": utc_stamp(), "machine": machine(), "rows": rows}, indent=2) + "\n"
    )
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
