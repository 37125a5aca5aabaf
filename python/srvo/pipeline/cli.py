"""``srvo run SEQ --out DIR``: the SR → odometry pipeline from the command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from srvo.cliutil import add_sr_backend_option, float_range, int_range, parse_size, positive_int

__all__ = ["add_run_subcommand", "format_summary"]


def add_run_subcommand(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Adds ``srvo run`` to the CLI's subparsers."""
    from srvo.data.camera_model import PRESETS as CAMERAS
    from srvo.sr.infer import METHODS, SR_PRECISIONS
    from srvo.vo import PRESETS, add_vignette_replay_argument

    p = sub.add_parser(
        "run",
        help="super-resolve and track a sequence (SR and odometry streamed on separate threads)",
        description="Run SEQ through optional on-the-fly degradation, super-resolution and the "
        "odometry; write DIR/trajectory.txt (TUM), trajectory.segments.txt (its rows' "
        "trajectory segments), frames.csv, run.json, trajectory.png and, with ground truth, "
        "metrics.json (ATE with every segment Sim(3)-aligned on its own).",
    )
    p.add_argument("sequence", type=Path, metavar="SEQ", help="sequence folder (TUM monoVO)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="run folder to write")
    sr = p.add_argument_group("super-resolution")
    sr.add_argument(
        "--sr", choices=("none", *METHODS), default="none", help="SR method (default none)"
    )
    sr.add_argument("--size", type=parse_size, default=(704, 528), help="SR output WxH")
    sr.add_argument("--model", type=Path, default=None, help="an exported .onnx model")
    sr.add_argument(
        "--sr-threads", type=int_range(1, 1024), default=1, help="threads of each SR session"
    )
    sr.add_argument(
        "--sr-workers",
        type=int_range(1, 1024),
        default=1,
        help="frames super-resolved at once, each on its own thread and SR session (one more "
        "model in memory per worker; same output as 1)",
    )
    add_sr_backend_option(
        sr,
        "SR backend (auto: the fastest at load time, which can differ between runs "
        "when two are close; name one to repeat a run exactly)",
    )
    sr.add_argument(
        "--sr-precision",
        choices=SR_PRECISIONS,
        default="auto",
        help="SR precision (bf16: OpenVINO on CPUs with native bf16)",
    )
    deg = p.add_argument_group("on-the-fly degradation (any of these turns it on)")
    deg.add_argument(
        "--degrade", type=parse_size, default=None, metavar="WxH", help="sensor size (320x240)"
    )
    deg.add_argument("--noise", type=float_range(0, 1), default=None, help="salt-and-pepper")
    deg.add_argument("--camera", choices=tuple(CAMERAS), default=None, help="camera preset")
    deg.add_argument("--seed", type=int_range(0), default=0)
    vo = p.add_argument_group("odometry")
    vo.add_argument("--preset", choices=PRESETS, default="default")
    vo.add_argument("--max-frames", type=positive_int, default=None)
    vo.add_argument("--queue", type=int_range(1, 1024), default=4, help="frames buffered")
    vo.add_argument(
        "--no-photometric",
        action="store_true",
        help="do not apply the photometric calibration (run as a camera without the files)",
    )
    vo.add_argument(
        "--online-vignette",
        action="store_true",
        help="without a vignette, estimate it from the tracked points and correct the frames "
        "once it has converged (as srvo vo --online-vignette)",
    )
    add_vignette_replay_argument(vo)
    out = p.add_argument_group("output")
    out.add_argument("--no-plot", action="store_true")
    out.add_argument("--json", action="store_true", help="print run.json and metrics as JSON")
    out.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_run)


def format_summary(summary: dict[str, Any], metrics: dict[str, Any] | None) -> list[str]:
    """The lines ``srvo run`` prints: counts, fps of each stage, and the ATE.

    As ``srvo vo``: the ATE aligns every trajectory segment on its own (Sim(3)) and pools the
    errors; with several segments a line for the longest one follows.
    """
    s = summary
    segments = int(s.get("segments", 1))
    lines = [
        f"{s['sequence']}: {s['tracked']}/{s['frames']} frames tracked, {s['keyframes']} "
        f"keyframes, {s['lost']} lost, {s['initializing']} initialising, {segments} "
        f"segment{'s' if segments != 1 else ''} "
        f"(odometry at {s['odometry_size'][0]}x{s['odometry_size'][1]}, sr {s['sr']})",
    ]
    fps = f"  fps (wall clock): end to end {s['fps_end_to_end']:.1f}"
    if s["fps_sr"] is not None:
        fps += f", SR alone {s['fps_sr']:.1f} ({s['sr_ms_mean']:.1f} ms/frame)"
    fps += f", odometry alone {s['fps_odometry']:.1f} ({s['vo_ms_mean']:.1f} ms/frame)"
    lines.append(fps)
    if metrics is None:
        lines.append("  no ground truth: metrics skipped")
    elif "ate_sim3_m" in metrics:
        m = metrics
        per = " per segment" if segments > 1 else ""
        paper = "longest segment, " if segments > 1 else ""
        lines.append(
            f"  ATE RMSE {m['ate_rmse_m']:.4f} m (Sim(3){per}) = "
            f"{m['ate_percent_of_length']:.3f} % of {m['trajectory_length_m']:.2f} m, "
            f"{m['ate_paper_rmse_m']:.4f} m ({paper}paper Eq. 1-4); completeness "
            f"{100 * m['completeness']:.0f} %{' (FAILED)' if m['failed'] else ''}"
        )
        if segments > 1:
            lines.append(
                f"  longest segment ({m['longest_segment_frames']} frames): "
                f"{1000 * m['ate_longest_segment_m']:.1f} mm = "
                f"{m['ate_longest_segment_percent']:.3f} % of its path"
            )
    else:
        lines.append(f"  failed: {metrics.get('error')}")
    return lines


def _run(args: argparse.Namespace) -> int:
    import json

    from srvo.pipeline.runner import run

    result = run(
        args.sequence,
        args.out,
        sr=args.sr,
        size=args.size,
        model=args.model,
        preset=args.preset,
        degrade=args.degrade,
        noise=args.noise,
        camera=args.camera,
        seed=args.seed,
        max_frames=args.max_frames,
        queue_size=args.queue,
        sr_threads=args.sr_threads,
        sr_workers=args.sr_workers,
        sr_backend=args.sr_backend,
        sr_precision=args.sr_precision,
        photometric=not args.no_photometric,
        online_vignette=args.online_vignette,
        vignette_replay_frames=args.vignette_replay_frames,
        overwrite=args.overwrite,
        plot=not args.no_plot,
        progress=True,
    )
    if args.json:
        print(json.dumps({"run": result.summary, "metrics": result.metrics}, indent=2))
        return 0
    if result.metrics is None:
        print(f"srvo run: warning: {args.sequence} has no ground truth", file=sys.stderr)
    for line in format_summary(result.summary, result.metrics):
        print(line)
    print(f"  -> {args.out}")
    return 0
