"""The ``srvo`` command line: one argparse subcommand per job, same names as the Python API.

``srvo demo`` is the quick start's main job; ``srvo synth``, ``srvo degrade``, ``srvo info`` and
``srvo convert`` make, inspect and convert sequences (any layout: ``--format``); ``srvo ate`` /
``srvo rpe`` score trajectories.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence as Seq
from pathlib import Path

from srvo.cliutil import float_range, int_range, parse_size, positive_float

__all__ = ["main", "parse_size"]  # parse_size: re-exported from srvo.cliutil

logger = logging.getLogger(__name__)


def _add_synth(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from srvo.data.scene import SCENES
    from srvo.data.synth import LENSES

    p = sub.add_parser("synth", help="render a synthetic sequence with exact ground truth")
    p.add_argument("out", type=Path, help="sequence folder to write")
    scene = p.add_argument_group("scene")
    scene.add_argument("--scene", choices=SCENES, default="room")
    scene.add_argument("--frames", type=int_range(1, 100_000), default=100)
    scene.add_argument("--seed", type=int_range(0), default=0)
    scene.add_argument("--fps", type=float_range(0, 1000, low_open=True), default=30.0)
    scene.add_argument(
        "--speed",
        type=float_range(0, 100, low_open=True),
        default=None,
        help="mean camera speed, m/s",
    )
    cam = p.add_argument_group("camera")
    cam.add_argument("--size", type=parse_size, default=(640, 480), help="WxH (default 640x480)")
    cam.add_argument("--lens", choices=LENSES, default="pinhole")
    cam.add_argument("--exposure-ms", type=positive_float, default=10.0)
    cam.add_argument(
        "--exposure-stops", type=float_range(0, 10), default=0.0, help="amplitude of exposure drift"
    )
    cam.add_argument(
        "--vignette", type=float_range(0, 1, high_open=True), default=0.0, help="v in 1 - v*r^2"
    )
    cam.add_argument(
        "--blur-samples", type=int_range(1, 64), default=1, help="sub-frame renders for motion blur"
    )
    cam.add_argument(
        "--supersample",
        type=int_range(1, 8),
        default=1,
        help="render at N x the size and average N x N blocks, as a sensor integrates its "
        "pixel (default 1: one sample per pixel; fine texture then aliases)",
    )
    out = p.add_argument_group("output")
    out.add_argument("--format", choices=("png", "jpg"), default="png")
    out.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_run_synth)


def _run_synth(args: argparse.Namespace) -> int:
    from srvo.data.synth import SynthConfig, synthesize

    w, h = args.size
    config = SynthConfig(
        frames=args.frames,
        width=w,
        height=h,
        scene=args.scene,
        seed=args.seed,
        fps=args.fps,
        lens=args.lens,
        speed_mps=args.speed,
        exposure_ms=args.exposure_ms,
        exposure_stops=args.exposure_stops,
        vignette=args.vignette,
        blur_samples=args.blur_samples,
        supersample=args.supersample,
        image_format=args.format,
    )
    print(synthesize(args.out, config, overwrite=args.overwrite))
    return 0


def _add_degrade(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from srvo.data.camera_model import PRESETS
    from srvo.data.degrade import ASPECT_RULES
    from srvo.data.layouts import add_layout_arguments

    p = sub.add_parser(
        "degrade", help="record a sequence through a low-cost camera model (default: the paper's)"
    )
    p.add_argument("sequence", type=Path, metavar="SEQ", help="source sequence folder")
    p.add_argument("out", type=Path, help="sequence folder to write")
    add_layout_arguments(p)
    p.add_argument("--size", type=parse_size, default=(320, 240), help="WxH (default 320x240)")
    p.add_argument(
        "--camera",
        choices=tuple(PRESETS),
        default="paper",
        help="camera-model preset (default paper)",
    )
    p.add_argument(
        "--noise",
        type=float_range(0, 1),
        default=None,
        help="salt-and-pepper fraction (default: the preset's)",
    )
    p.add_argument("--seed", type=int_range(0), default=0)
    p.add_argument("--aspect", choices=ASPECT_RULES, default="crop")
    p.add_argument(
        "--no-antialias", action="store_true", help="plain OpenCV cubic when downscaling"
    )
    p.add_argument(
        "--exposure",
        choices=("preset", "report", "hide"),
        default="preset",
        help="write the true exposure to times.txt, or none as cheap cameras (default: preset's)",
    )
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_run_degrade)


def _run_degrade(args: argparse.Namespace) -> int:
    from srvo.data.degrade import DegradeConfig, degrade_sequence
    from srvo.data.layouts import open_from_args

    w, h = args.size
    config = DegradeConfig(
        w,
        h,
        args.noise,
        args.seed,
        args.aspect,
        not args.no_antialias,
        camera=args.camera,
        report_exposure={"preset": None, "report": True, "hide": False}[args.exposure],
    )
    seq = open_from_args(args)
    print(degrade_sequence(seq, args.out, config, overwrite=args.overwrite))
    return 0


def _add_suite(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from srvo.data.suites import SUITES

    p = sub.add_parser("suite", help="render and record a named benchmark suite")
    p.add_argument("name", choices=tuple(SUITES))
    p.add_argument("out", type=Path, help="folder for the suite")
    p.add_argument(
        "--frames",
        type=int_range(1, 100_000),
        default=None,
        help="override every sequence's length",
    )
    p.add_argument(
        "--supersample",
        type=int_range(1, 8),
        default=1,
        help="render at N x the size and average N x N blocks (default 1, the suites' "
        "definition: one sample per pixel, so distant texture aliases)",
    )
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_run_suite)


def _run_suite(args: argparse.Namespace) -> int:
    from srvo.data.suites import build_suite

    manifest = build_suite(
        args.name,
        args.out,
        frames=args.frames,
        supersample=args.supersample,
        overwrite=args.overwrite,
    )
    sequences = manifest["sequences"]
    assert isinstance(sequences, list)
    inputs = sum(len(s["inputs"]) for s in sequences)
    print(
        f"{args.out}: suite '{args.name}' v{manifest['version']}: {len(sequences)} renders, "
        f"{inputs} recorded inputs in {manifest['seconds']} s (manifest.json)"
    )
    return 0


def _add_info(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from srvo.data.layouts import add_layout_arguments

    p = sub.add_parser("info", help="summarise a sequence folder (any layout)")
    p.add_argument("sequence", type=Path, metavar="SEQ")
    add_layout_arguments(p)
    p.set_defaults(func=_run_info)


def _run_info(args: argparse.Namespace) -> int:
    from srvo.data.layouts import associate_frames, open_from_args

    seq = open_from_args(args)
    cal = seq.calibration
    t = seq.timestamps_secs
    print(
        f"{seq.root}: {seq.layout}, {len(seq)} frames from {seq.images.location.name}, "
        f"{t[-1] - t[0]:.3f} s"
    )
    print(f"  camera   {cal.camera}")
    print(f"  output   {cal.output} {cal.output_width}x{cal.output_height}")
    print(f"  exposure {'reported' if seq.exposures_ms is not None else 'not reported'}")
    print(
        "  photometric: response "
        f"{'yes' if seq.photometric.inverse_response is not None else 'linear'}, "
        f"vignette {'yes' if seq.photometric.vignette is not None else 'none'}"
    )
    gt = seq.groundtruth
    print(f"  ground truth: {len(gt) if gt is not None else 0} poses")
    if gt is not None:
        print(f"  association: {associate_frames(t, gt)}")
    seq.close()
    return 0


def _add_convert(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from srvo.data.layouts import add_layout_arguments

    p = sub.add_parser(
        "convert",
        help="write any sequence layout as a TUM monoVO folder (what DSO reads)",
        description="Write SEQ (TUM monoVO, TUM RGB-D, EuRoC MAV or KITTI odometry) as a TUM "
        "monoVO folder OUT: grey PNG frames, times.txt, camera.txt, groundtruth.txt.",
    )
    p.add_argument("sequence", type=Path, metavar="SEQ")
    p.add_argument("out", type=Path, metavar="OUT")
    add_layout_arguments(p)
    p.add_argument(
        "--rectify",
        action="store_true",
        help="write frames rectified to the pinhole output (for DSO with OpenCV k3 models)",
    )
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_run_convert)


def _run_convert(args: argparse.Namespace) -> int:
    from srvo.data.layouts import open_from_args
    from srvo.data.layouts.convert import convert_sequence

    seq = open_from_args(args)
    try:
        print(convert_sequence(seq, args.out, rectify=args.rectify, overwrite=args.overwrite))
    finally:
        seq.close()
    return 0


def _add_demo(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "demo",
        help="the quick start: odometry on original, LR, bicubic, median+bicubic and fast-SR "
        "frames of a rendered sequence, with a report",
    )
    p.add_argument(
        "--out", type=Path, default=Path("out/demo"), help="folder for the demo (replaced)"
    )
    p.add_argument(
        "--frames",
        type=int_range(2, 10_000),
        default=120,
        help="sequence length (default 120, about 2 minutes of demo on 2 cores)",
    )
    p.add_argument("--seed", type=int_range(0), default=0)
    p.set_defaults(func=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from srvo.demo import run_demo

    run_demo(args.out, frames=args.frames, seed=args.seed)
    return 0


def _parser() -> argparse.ArgumentParser:
    from srvo import __version__
    from srvo.eval.cli import add_eval_subcommands
    from srvo.experiments.cli import add_experiment_subcommand
    from srvo.pipeline.cli import add_run_subcommand
    from srvo.sr.cli import add_sr_subcommands
    from srvo.vo import add_vo_subcommand

    parser = argparse.ArgumentParser(
        prog="srvo", description=__doc__.splitlines()[0] if __doc__ else None
    )
    parser.add_argument("--version", action="version", version=f"srvo {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error, not one line"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_demo(sub)
    add_run_subcommand(sub)
    _add_synth(sub)
    _add_degrade(sub)
    _add_suite(sub)
    _add_info(sub)
    _add_convert(sub)
    add_vo_subcommand(sub)
    add_eval_subcommands(sub)
    add_sr_subcommands(sub)
    add_experiment_subcommand(sub)
    return parser


def main(argv: Seq[str] | None = None) -> int:
    """Runs the CLI; returns the process exit code.

    A bad option is exit code 2 (argparse); a user error (a bad or missing file, an existing
    output, a bad value) prints one line ``srvo CMD: error: ...`` and is exit code 1 (with
    ``--debug``, the traceback instead); Ctrl-C is exit code 130. Outputs are atomic, so none of
    these leaves a half-written folder behind.
    """
    from srvo.errors import OutputExistsError, SrvoError

    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s"
    )
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        if args.debug:
            raise
        print(f"srvo {args.command}: interrupted; no output was left half-written", file=sys.stderr)
        return 130
    except (SrvoError, OSError, ValueError, ImportError) as error:
        if args.debug:
            raise
        message = error.cli_message() if isinstance(error, OutputExistsError) else str(error)
        print(f"srvo {args.command}: error: {message}", file=sys.stderr)
        return 1
