"""``srvo demo``: the README's main command, the paper's experiment in miniature.

Renders one short room sequence at 704×528 (the paper's SR target size), records it as the
paper's low-cost camera does (320×240, 0.4 % salt-and-pepper), and runs the pipeline
(:func:`srvo.pipeline.run`) on five inputs, as the rows of the paper's Table 2:

1. ``original``: the clean 704×528 frames (the paper's HR reference);
2. ``LR``: the noisy 320×240 frames as they are;
3. ``bicubic``: noisy frames bicubic-upsampled to 704×528 (the paper's baseline);
4. ``median+bicubic``: switching median, then bicubic;
5. ``fast SR``: the shipped fast model (onnxruntime, no torch).

It prints a Table-2-shaped table (ATE RMSE after Sim(3) and after the paper's Eq. 1–4 alignment,
completeness, fps) and writes ``OUT/report.md`` with ``trajectories.png`` (estimates over ground
truth, like Fig. 6) and ``sr_crops.png`` (zoomed SR outputs, like Fig. 5). Everything is written
atomically into ``OUT`` (one srvo output folder, replaced on each run).
"""

from __future__ import annotations

import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from srvo.machine import cpu_model

__all__ = ["DEMO_METHODS", "DemoRow", "demo_table", "run_demo"]

HR_SIZE = (704, 528)
LR_SIZE = (320, 240)
NOISE = 0.004

#: (label, input folder, SR method) of each row.
DEMO_METHODS: tuple[tuple[str, str, str], ...] = (
    ("original 704x528", "render", "none"),
    ("LR 320x240", "lr", "none"),
    ("bicubic", "lr", "bicubic"),
    ("median+bicubic", "lr", "median_bicubic"),
    ("fast SR", "lr", "fast"),
)


@dataclass(frozen=True)
class DemoRow:
    """One row of the demo's table."""

    label: str
    sr: str
    ate_sim3_m: float
    ate_paper_m: float
    completeness: float
    failed: bool
    tracked: int
    frames: int
    fps: float
    sr_ms: float
    vo_ms: float


def _row(label: str, result: Any) -> DemoRow:
    m = result.metrics or {}
    s = result.summary
    return DemoRow(
        label,
        s["sr"],
        float(m.get("ate_rmse_m", math.nan)),
        float(m.get("ate_paper_rmse_m", math.nan)),
        float(m.get("completeness", 0.0)),
        bool(m.get("failed", True)),
        s["tracked"],
        s["frames"],
        s["fps_end_to_end"],
        s["sr_ms_mean"],
        s["vo_ms_mean"],
    )


def demo_table(rows: list[DemoRow]) -> str:
    """The table as markdown (also what ``srvo demo`` prints)."""
    lines = [
        "| input | ATE RMSE Sim(3) (mm) | ATE RMSE Eq. 1-4 (mm) | completeness | tracked "
        "| fps (end to end) | SR ms | VO ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        verdict = " (failed)" if r.failed else ""
        lines.append(
            f"| {r.label} | {1e3 * r.ate_sim3_m:.1f} | {1e3 * r.ate_paper_m:.1f} | "
            f"{100 * r.completeness:.0f} %{verdict} | {r.tracked}/{r.frames} | {r.fps:.1f} | "
            f"{r.sr_ms:.1f} | {r.vo_ms:.1f} |"
        )
    return "\n".join(lines)


def run_demo(
    out: str | Path = "out/demo",
    *,
    frames: int = 120,
    seed: int = 0,
    echo: Any = print,
) -> list[DemoRow]:
    """Runs the demo (module docstring) into ``out``; returns the table's rows.

    Raises:
        UnsafeOutputError: ``out`` exists and was not written by srvo.
        ValueError: ``frames`` < 2.
    """
    from srvo.data.degrade import DegradeConfig, degrade_sequence
    from srvo.data.synth import SynthConfig, synthesize
    from srvo.outputs import AtomicDir
    from srvo.pipeline import run

    if frames < 2:
        raise ValueError(f"the demo needs at least 2 frames, got {frames}")
    start = time.perf_counter()
    with AtomicDir(out, kind="demo", overwrite=True) as folder:
        root = folder.staging
        echo(
            synthesize(
                root / "render", SynthConfig(frames=frames, width=704, height=528, seed=seed)
            )
        )
        config = DegradeConfig(*LR_SIZE, noise=NOISE, seed=seed + 1)
        echo(degrade_sequence(root / "render", root / "lr", config))
        rows: list[DemoRow] = []
        results: dict[str, Any] = {}
        for label, folder_name, sr in DEMO_METHODS:
            result = run(
                root / folder_name,
                root / "runs" / label.split()[0].replace("+", "_").lower(),
                sr=sr,
                size=HR_SIZE,
                plot=False,
            )
            results[label] = result
            rows.append(_row(label, result))
            r = rows[-1]
            echo(
                f"  {label:<17} ATE {1e3 * r.ate_sim3_m:7.1f} mm, completeness "
                f"{100 * r.completeness:3.0f} %, {r.fps:5.1f} frames/s"
            )
        _write_figures(root, results, frames)
        seconds = time.perf_counter() - start
        report = _report(rows, frames, seconds)
        (root / "report.md").write_text(report)
    echo("")
    echo(demo_table(rows))
    echo(f"\nreport: {Path(out) / 'report.md'} ({seconds:.0f} s)")
    return rows


def _write_figures(root: Path, results: dict[str, Any], frames: int) -> None:
    from srvo.data.sequence import Sequence
    from srvo.eval import AlignmentError, ate
    from srvo.figures import PanelTrajectory, sr_crops_figure, textured_crop, trajectory_panels
    from srvo.sr import SuperResolver, psnr

    gt = next(iter(results.values())).groundtruth
    panels = {}
    for label, result in results.items():
        est = result.trajectory
        positions = None
        subtitle = "never initialised"
        if len(est) >= 3:
            try:
                aligned = ate(gt, est, align_method="sim3", min_completeness=0.0)
                positions = aligned.alignment.apply_to_positions(est.positions)
                m = result.metrics or {}
                subtitle = (
                    f"ATE {1e3 * aligned.rmse:.1f} mm, {100 * m.get('completeness', 0):.0f} % "
                    "of frames"
                )
            except (AlignmentError, ValueError) as error:
                subtitle = str(error)[:60]
        panels[label] = PanelTrajectory(positions, subtitle)
    figure = trajectory_panels(
        gt.positions, panels, title=f"odometry on each input, Sim(3)-aligned ({frames} frames)"
    )
    figure.savefig(root / "trajectories.png", dpi=110)
    index = frames // 2
    truth_seq, lr_seq = Sequence(root / "render"), Sequence(root / "lr")
    try:
        truth, lr = truth_seq.frame(index), lr_seq.frame(index)
    finally:
        truth_seq.close()
        lr_seq.close()
    outputs = {"ground truth": truth, "LR input": lr}
    for label, method in (
        ("bicubic", "bicubic"),
        ("median+bicubic", "median_bicubic"),
        ("fast SR", "fast"),
    ):
        image = SuperResolver(method, size=HR_SIZE)(lr)
        outputs[f"{label}, {psnr(image, truth):.2f} dB"] = image
    crop = textured_crop(truth, 160, 120)
    figure = sr_crops_figure(
        truth, outputs, crop, title=f"frame {index}: 320x240 + 0.4 % salt-and-pepper -> 704x528"
    )
    figure.savefig(root / "sr_crops.png", dpi=110)


def _report(rows: list[DemoRow], frames: int, seconds: float) -> str:
    from srvo import __version__

    cpu = cpu_model()
    return f"""# srvo demo

srvo {__version__}, {time.strftime("%Y-%m-%d")}, {cpu} ({platform.machine()}), {seconds:.0f} s.

One rendered room sequence, {frames} frames at 704x528 (ground truth exact), recorded as the
reference paper's low-cost camera: 320x240 with 0.4 % salt-and-pepper. The odometry ran on each
input below; SR outputs are 704x528. ATE is the RMSE of the positions after Sim(3) alignment
(Umeyama, as `evo_ape -as`) and after the paper's Eq. 1-4 alignment; completeness is the fraction
of ground-truth frames with a pose (the first frames before initialisation count as missing); a
run under 90 % or without a finite RMSE is *failed*. fps is wall clock, end to end (reading,
SR, odometry; SR and odometry on two threads) on this machine.

{demo_table(rows)}

![trajectories](trajectories.png)

*Estimates over ground truth, top view, one panel per input (cf. the paper's Fig. 6).*

![SR crops](sr_crops.png)

*The red box of the ground-truth frame in each input (cf. the paper's Fig. 5); PSNR of the
whole frame against the ground truth.*

Read this as one sequence, one run: the numbers are exact for this render and deterministic,
but a single short sequence says little about which method is better in general: at these
sub-millimetre errors, one run's differences between methods are of the size of the run-to-run
spread under small setting changes (up to 2x, `bench/results/vo_sensitivity.md`). The `srvo
experiment table2` report runs the full grid (9 sequences of 300 frames, both resolutions) with
repeats.
"""
