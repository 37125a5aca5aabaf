"""``srvo ate`` and ``srvo rpe`` subcommands (reference trajectory first, as evo).

:func:`add_eval_subcommands` registers both on the main ``srvo`` parser's subparsers; each sets
``func`` to its runner, which returns the exit status: 0 on success, 1 when the evaluation
cannot be done (missing or malformed file, no matching stamps, degenerate alignment), with the
reason on stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from srvo.cliutil import float_range, positive_int
from srvo.eval.align import ALIGN_METHODS
from srvo.eval.associate import EVO_MAX_DIFF_SECS
from srvo.eval.metrics import DEFAULT_MIN_COMPLETENESS, ErrorStats, ate, rpe
from srvo.eval.segments import read_segments, segmented_ate
from srvo.eval.trajectory import DUPLICATE_POLICIES, read_tum

__all__ = ["add_eval_subcommands", "run_ate", "run_rpe"]

logger = logging.getLogger(__name__)

# TrajectoryFormatError, AssociationError and AlignmentError are ValueErrors.
_EVAL_ERRORS = (FileNotFoundError, ValueError)
_STAT_NAMES = ("rmse", "mean", "median", "std", "min", "max", "sse")


def _add_common_arguments(parser: argparse.ArgumentParser, *, default_align: str) -> None:
    parser.add_argument("gt", type=Path, metavar="GT", help="reference trajectory (TUM format)")
    parser.add_argument("est", type=Path, metavar="EST", help="estimated trajectory (TUM format)")
    algorithm = parser.add_argument_group("algorithm options")
    algorithm.add_argument(
        "--align",
        choices=ALIGN_METHODS,
        default=default_align,
        help=(
            "alignment of the estimate: sim3 = Umeyama with scale (evo -as), se3 = without "
            "scale (evo -a), paper = the paper's Eq. 1-4 scale, none (default: %(default)s)"
        ),
    )
    algorithm.add_argument(
        "--max-diff",
        type=float_range(0),
        default=EVO_MAX_DIFF_SECS,
        metavar="SECS",
        help="max. timestamp difference for association in seconds (default: %(default)s)",
    )
    algorithm.add_argument(
        "--duplicate-timestamps",
        choices=DUPLICATE_POLICIES,
        default="error",
        help="a repeated timestamp is an error, or keep the first row (default: %(default)s)",
    )
    output = parser.add_argument_group("output options")
    output.add_argument("--json", action="store_true", help="print one JSON object to stdout")


def add_eval_subcommands(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> None:
    """Registers the ``ate`` and ``rpe`` subcommands.

    Each subparser sets ``func`` (:func:`run_ate` / :func:`run_rpe`), to be called with the
    parsed arguments.

    Args:
        subparsers: The result of ``parser.add_subparsers()`` of the main ``srvo`` parser.
    """
    ate_parser = subparsers.add_parser(
        "ate",
        help="absolute trajectory error (as evo_ape tum GT EST)",
        description="Absolute trajectory error (translation) after alignment, as evo_ape.",
    )
    _add_common_arguments(ate_parser, default_align="sim3")
    ate_parser.add_argument(
        "--min-completeness",
        type=float_range(0, 1),
        default=DEFAULT_MIN_COMPLETENESS,
        metavar="FRACTION",
        help="fraction of GT frames needed for the run not to count as failed "
        "(default: %(default)s)",
    )
    ate_parser.add_argument(
        "--segments",
        type=Path,
        metavar="TXT",
        help="segment sidecar of EST ('timestamp segment' rows, as srvo vo writes): align "
        "every segment on its own with Sim(3) and report each, the longest and all pooled",
    )
    ate_parser.add_argument(
        "--plot",
        type=Path,
        metavar="PNG",
        help="save top view, 3D view and error over time",
    )
    ate_parser.set_defaults(func=run_ate)

    rpe_parser = subparsers.add_parser(
        "rpe",
        help="relative pose error (as evo_rpe tum GT EST)",
        description="Relative pose error over a fixed number of frames, as evo_rpe.",
    )
    _add_common_arguments(rpe_parser, default_align="none")
    rpe_parser.add_argument(
        "--delta",
        type=positive_int,
        default=1,
        metavar="FRAMES",
        help="frame distance (default: 1)",
    )
    rpe_parser.add_argument(
        "--all-pairs",
        action="store_true",
        help="use all pairs instead of consecutive pairs",
    )
    rpe_parser.set_defaults(func=run_rpe)


def _format_stats(title: str, stats: ErrorStats, unit: str) -> str:
    lines = [title]
    lines.extend(f"{name:>10}  {getattr(stats, name):.6f} {unit}" for name in _STAT_NAMES)
    return "\n".join(lines)


def _fail(command: str, error: Exception) -> int:
    print(f"srvo {command}: error: {error}", file=sys.stderr)
    return 1


def run_ate(args: argparse.Namespace) -> int:
    """Runs ``srvo ate GT EST``.

    Args:
        args: Parsed arguments of the ``ate`` subparser.

    Returns:
        0 on success, 1 if the evaluation failed (reason on stderr).
    """
    if args.segments is not None:
        return _run_segmented_ate(args)
    try:
        gt = read_tum(args.gt, duplicate_timestamps=args.duplicate_timestamps)
        result = ate(
            gt,
            read_tum(args.est, duplicate_timestamps=args.duplicate_timestamps),
            align_method=args.align,
            max_diff_secs=args.max_diff,
            min_completeness=args.min_completeness,
        )
    except _EVAL_ERRORS as error:
        return _fail("ate", error)
    if args.plot is not None:
        try:  # matplotlib is imported only when plotting
            from srvo.eval.plots import save_ate_plot
        except ImportError as error:
            raise ImportError("install matplotlib (srvo[eval]) to use --plot") from error

        save_ate_plot(result, args.plot, gt_positions=gt.positions, label=args.est.name)
        logger.info("saved plot to %s", args.plot)
    if args.json:
        summary = {"gt": str(args.gt), "est": str(args.est), **result.to_dict()}
        print(json.dumps(summary, allow_nan=False))
        return 0
    print(
        _format_stats(
            f"ATE w.r.t. translation (m), {args.align} alignment, "
            f"scale {result.alignment.scale:.10f}",
            result.stats,
            "m",
        )
    )
    print(f"{'pairs':>10}  {result.pairs} (max. diff. {args.max_diff} s)")
    status = "FAILED" if result.failed else "ok"
    print(f"{'complete':>10}  {result.completeness:.4f} ({status})")
    return 0


def _run_segmented_ate(args: argparse.Namespace) -> int:
    """``srvo ate GT EST --segments TXT``: every segment Sim(3)-aligned on its own."""
    try:
        gt = read_tum(args.gt, duplicate_timestamps=args.duplicate_timestamps)
        est = read_tum(args.est, duplicate_timestamps=args.duplicate_timestamps)
        stamps, segments = read_segments(args.segments)
        if len(stamps) != len(est) or not np.allclose(stamps, est.timestamps_secs, atol=1e-6):
            raise ValueError(f"{args.segments}: its timestamps are not those of {args.est}")
        if args.align != "sim3" or args.plot is not None:
            raise ValueError("--segments aligns with sim3 and does not plot")
        result = segmented_ate(
            gt,
            est,
            segments,
            max_diff_secs=args.max_diff,
            min_completeness=args.min_completeness,
        )
    except _EVAL_ERRORS as error:
        return _fail("ate", error)
    if args.json:
        summary = {"gt": str(args.gt), "est": str(args.est), **result.to_dict()}
        print(json.dumps(summary, allow_nan=False))
        return 0
    print("ATE w.r.t. translation (m), every segment sim3-aligned on its own")
    for segment, frames in sorted(result.frames_per_segment.items()):
        seg = result.per_segment.get(segment)
        rmse = (
            "not aligned"
            if seg is None
            else f"rmse {seg.rmse:.6f} m, scale {seg.alignment.scale:.6f}"
        )
        print(f"{'segment':>10}  {segment}: {frames} frames, {rmse}")
    print(f"{'longest':>10}  segment {result.longest}: rmse {result.longest_rmse:.6f} m")
    print(f"{'pooled':>10}  rmse {result.pooled_rmse:.6f} m")
    status = "FAILED" if result.failed else "ok"
    print(f"{'complete':>10}  {result.completeness:.4f} ({status})")
    return 0


def run_rpe(args: argparse.Namespace) -> int:
    """Runs ``srvo rpe GT EST``.

    Args:
        args: Parsed arguments of the ``rpe`` subparser.

    Returns:
        0 on success, 1 if the evaluation failed (reason on stderr).
    """
    try:
        result = rpe(
            read_tum(args.gt, duplicate_timestamps=args.duplicate_timestamps),
            read_tum(args.est, duplicate_timestamps=args.duplicate_timestamps),
            delta_frames=args.delta,
            all_pairs=args.all_pairs,
            align_method=args.align,
            max_diff_secs=args.max_diff,
        )
    except _EVAL_ERRORS as error:
        return _fail("rpe", error)
    if args.json:
        summary = {"gt": str(args.gt), "est": str(args.est), **result.to_dict()}
        print(json.dumps(summary, allow_nan=False))
        return 0
    what = f"delta {result.delta_frames} frames, {args.align} alignment"
    print(_format_stats(f"RPE w.r.t. translation (m), {what}", result.trans, "m"))
    print(_format_stats(f"RPE w.r.t. rotation angle (deg), {what}", result.rot_deg, "deg"))
    print(f"{'pairs':>10}  {result.rpe_pairs} of {result.pairs} associated poses")
    return 0
