"""Camera-model benchmark and report: speed per preset, a strip of crops, PSNR against clean,
and the time to build each suite. Writes bench/results/camera_model.md and
bench/results/camera_model_strip.png.

Run: ``python bench/bench_camera_model.py`` (after ``make setup``). The issue's target is
≥ 10 frames/s at 704×528 for the ``mild`` preset (source render 704×528, sensor 704×528),
end to end: read, velocity from depth and poses, every stage, write.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import cv2
import numpy as np

from bench_data import report_header  # type: ignore[import-not-found]
from srvo.data.camera_model import PRESETS
from srvo.data.degrade import DegradeConfig, degrade_sequence
from srvo.data.sequence import Sequence
from srvo.data.suites import SUITES, build_suite
from srvo.data.synth import SynthConfig, synthesize

RESULTS = Path(__file__).resolve().parent / "results"


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return math.inf if mse == 0 else 10 * math.log10(255.0**2 / mse)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--suite-frames", type=int, default=20, help="frames per suite sequence")
    args = parser.parse_args()
    rows, strip = [], []
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "src"
        synthesize(
            src, SynthConfig(frames=args.frames, width=704, height=528, speed_mps=1.0, seed=4)
        )
        outputs = {}
        for name in PRESETS:
            out = Path(tmp) / name
            s = degrade_sequence(src, out, DegradeConfig(704, 528, seed=1, camera=name))
            outputs[name] = out
            rows.append((name, 1e3 * s.seconds / s.frames, s.frames / s.seconds))
        k = args.frames // 2
        clean = Sequence(outputs["clean"]).frame(k)
        psnrs = {}
        for name, out in outputs.items():
            frame = Sequence(out).frame(k)
            psnrs[name] = psnr(frame, clean)
            crop = frame[140:396, 224:480].copy()
            cv2.putText(crop, name, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, 255, 2, cv2.LINE_AA)
            cv2.putText(crop, name, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, 0, 1, cv2.LINE_AA)
            strip.append(crop)
        suite_rows = []
        for name in SUITES:
            frames = None if name == "tiny" else args.suite_frames
            m = build_suite(name, Path(tmp) / f"suite_{name}", frames=frames)
            seqs = m["sequences"]
            assert isinstance(seqs, list)
            n_inputs = sum(len(s["inputs"]) for s in seqs)
            suite_rows.append(
                (name, len(seqs), n_inputs, frames or seqs[0]["frames"], m["seconds"])
            )
    RESULTS.mkdir(exist_ok=True)
    cv2.imwrite(str(RESULTS / "camera_model_strip.png"), np.hstack(strip))
    script = "python bench/bench_camera_model.py"
    command = f"{script} --frames {args.frames} --suite-frames {args.suite_frames}"
    lines = [
        *report_header("Camera model: speed, what each preset does, suite build times", command),
        "- source: a 704x528 room render at 1 m/s; every preset records it at 704x528"
        " (read, velocity, stages, PNG write: end to end)",
        "- target: `mild` ≥ 10 frames/s",
        "",
        "| preset | ms/frame | frames/s | PSNR vs clean (dB), frame "
        + str(args.frames // 2)
        + " |",
        "|---|---:|---:|---:|",
    ]
    for name, ms, fps in rows:
        lines.append(f"| {name} | {ms:.1f} | {fps:.1f} | {psnrs[name]:.2f} |")
    lines += [
        "",
        "![crops per preset](camera_model_strip.png)",
        "",
        "Crops (256x256) of the same frame, left to right: " + ", ".join(PRESETS) + ".",
        "The gamma response of `mild` and above brightens shadows, which alone costs PSNR against",
        "the linear clean frame; `vignette.png`/`pcalib.txt` in each output undo it.",
        "",
        "## Suite build times",
        "",
        "| suite | renders | recorded inputs | frames each | seconds |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, n, inputs, frames, secs in suite_rows:
        lines.append(f"| {name} | {n} | {inputs} | {frames} | {secs:.1f} |")
    lines.append("")
    lines.append(f"Suites other than `tiny` were built with `--frames {args.suite_frames}`; full")
    lines.append("length is 300 frames, so their full build takes about 300/N times as long.")
    (RESULTS / "camera_model.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
