"""Monocular odometry over a sequence folder: ``srvo vo`` and :func:`run_odometry`.

Frames are read with the data layer (photometric calibration applied when the folder has
``pcalib.txt`` / ``vignette.png``, rectified to the output pinhole camera, exposures from
``times.txt``) and fed one by one to the Rust engine :class:`srvo._srvo.Odometry`. Outputs are
written atomically (a temporary sibling renamed into place).

When tracking is given up the engine starts a new map, a new trajectory *segment* with its own
scale. ``srvo vo`` writes each trajectory row's segment to a sidecar next to the TUM file
(``traj.txt`` → ``traj.segments.txt``, rows ``timestamp segment``; see
:mod:`srvo.eval.segments`), and the ATE in the summary aligns every segment on its own.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PRESETS",
    "VoRun",
    "ate_summary",
    "final_statuses",
    "run_odometry",
    "trajectory_from_matrices",
    "write_ply",
]

#: Odometry presets: ``default`` (DSO preset 0) and ``fast`` (DSO preset 2: its point and
#: keyframe budget, and frames reduced by pixel area to about 424×320 inside the engine).
PRESETS = ("default", "fast")

DEFAULT_VIGNETTE_REPLAY_FRAMES = 300
"""Replay the run from its first frame when the online vignette converges before this frame.

The estimate is fitted on frames tracked uncorrected, and until it converges (frames 19–65 of
the ``hard`` suite's 150) the map is built on them; corrected frames tracked against that map
disagree with it where the fall-off is strongest. Starting again with every frame corrected
costs the frames up to convergence once more and, on the ``hard`` suite's open-scene
``vignette`` runs without calibration files, took the longest-segment ATE from 0.169 to
0.119 % of the path (320×240, seed 1) and from 0.318 to 0.189 % (192×144)
(``bench/results/vo_hard.md``). Later than this, a replay costs more than it can repair.
"""


@dataclass
class VoRun:
    """What one odometry run produced.

    Attributes:
        trajectory: Camera-to-world pose of every tracked frame (a :class:`srvo.eval.Trajectory`).
        keyframes: Keyframe poses (latest estimates).
        points: ``(N, 3)`` float32 world points of the map.
        statuses: Per input frame, at the end of the run: ``"initializing"``, ``"tracking"``
            or ``"lost"`` (frames seen while initialising read ``"tracking"`` once they were
            tracked against the first keyframe; ``summary["backfilled"]`` counts them).
        milliseconds: Per input frame, wall-clock time in the engine.
        segments: ``(N,)`` int64, the trajectory segment of every row of ``trajectory``.
        summary: Counts, timings and (with ground truth) the Sim(3) ATE.
        vignette: The online vignette estimate (:mod:`srvo.vignetting`), when one was made, in
            the domain of the frames it corrected (``V`` once the frames were linearised).
        response: The online response estimate (:mod:`srvo.response`), when one was made
            (possibly unobservable: its ``reason`` says why): the best one, refined or not.
        applied_response: The estimate the frames of the final pass were linearised with
            (``None`` when none was applied): what ``srvo vo --response-out`` writes, so that
            it and ``vignette`` describe the same frames. It differs from ``response`` when
            the refit moved ``γ̂`` by no more than the restart tolerance (no third pass).
    """

    trajectory: Any
    keyframes: Any
    points: NDArray[np.float32]
    statuses: list[str]
    milliseconds: NDArray[np.float64]
    segments: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    summary: dict[str, Any] = field(default_factory=dict)
    vignette: Any = None
    response: Any = None
    applied_response: Any = None


def trajectory_from_matrices(timestamps: NDArray[np.float64], poses: NDArray[np.float64]) -> Any:
    """A :class:`srvo.eval.Trajectory` from ``(N,)`` timestamps and ``(N, 4, 4)`` poses."""
    from srvo.data.sequence import trajectory_from_poses
    from srvo.eval import Trajectory

    if len(timestamps) == 0:
        return Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
    return trajectory_from_poses(timestamps, poses)


def final_statuses(odometry: Any, streamed: list[str]) -> tuple[list[str], int]:
    """Every frame's final status and how many frames were backfilled.

    Frames seen while initialising read ``"initializing"`` in their ``track`` result but get a
    pose once the map exists (tracked against the first keyframe); the engine's
    ``statuses()`` says so. Returns those statuses and the count of frames that changed from
    ``"initializing"`` to ``"tracking"``.
    """
    final: list[str] = list(odometry.statuses())
    if len(final) != len(streamed):
        raise ValueError(f"{len(final)} engine statuses for {len(streamed)} frames tracked")
    backfilled = sum(
        1 for a, b in zip(streamed, final, strict=True) if a == "initializing" and b == "tracking"
    )
    return final, backfilled


def write_ply(path: str | Path, points: NDArray[np.float32]) -> None:
    """Writes ``(N, 3)`` points as an ASCII PLY point cloud (atomically)."""
    from srvo.outputs import atomic_write_text

    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    header = (
        f"ply\nformat ascii 1.0\nelement vertex {len(pts)}\n"
        "property float x\nproperty float y\nproperty float z\nend_header\n"
    )
    body = "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in pts)
    atomic_write_text(path, header + body)


def run_odometry(
    sequence: str | Path,
    *,
    preset: str = "default",
    max_frames: int | None = None,
    progress: bool = False,
    photometric: bool = True,
    online_vignette: bool = False,
    vignette_replay_frames: int = DEFAULT_VIGNETTE_REPLAY_FRAMES,
    online_response: bool = True,
    response_restart_tolerance: float | None = None,
    impulse_threshold: float | None = None,
    settings: Mapping[str, float | int | bool] | None = None,
) -> VoRun:
    """Runs the odometry over a sequence folder (TUM monoVO layout).

    Args:
        sequence: The folder.
        preset: ``"default"`` or ``"fast"``.
        max_frames: Process only the first ``max_frames`` frames.
        progress: Print a progress line to stderr.
        photometric: Apply the folder's ``pcalib.txt`` / ``vignette.png`` (when it has them);
            ``False`` feeds the raw frames, as from a camera without calibration files
            (exposures from ``times.txt`` are still used).
        online_vignette: When no ``vignette.png`` is applied, estimate the vignetting from
            the tracked points (:class:`srvo.vignetting.OnlineVignette`) and correct the
            frames once it has converged; ``summary["vignette"]`` reports it.
        vignette_replay_frames: When the online estimate converges at frame ``k`` with
            ``k < vignette_replay_frames``, the odometry starts again from the first frame
            with every frame corrected (see :data:`DEFAULT_VIGNETTE_REPLAY_FRAMES`); the
            ``k + 1`` frames run twice and the wall clock counts both passes. 0: never.
        online_response: With the online vignette and no ``pcalib.txt`` applied, also fit a
            gamma response from its exposures against ``times.txt``'s (:mod:`srvo.response`)
            and, when the run starts again from the first frame, linearise every frame with
            it (and divide by the vignette raised to ``γ̂``, the vignette of linear frames);
            ``summary["response"]`` reports it. A late convergence (no replay) only reports
            the estimate: linearising mid-run would break the map's brightness model. On the
            linearised replay the estimate is refitted and, when it moves by more than
            ``response_restart_tolerance``, the run starts a third time linearised with it
            (:class:`srvo.vignetting.OnlineVignette`; ``summary["response"]["passes"]``).
        response_restart_tolerance: ``None``: :data:`srvo.response.RESTART_TOLERANCE`;
            ``math.inf``: never a third pass (the refined ``γ̂`` is only reported).
        impulse_threshold: The engine's impulse filter (0–255 units; a pixel beyond all
            eight neighbours by more is replaced by its 3×3 median; 0 turns it off; ``None``
            keeps the engine's default, 40).
        settings: Engine config overrides on top of ``preset`` (the keys of
            :class:`srvo.Odometry`'s config dict, e.g. ``{"huber": 12.0}``; an unknown key
            raises ``ValueError`` listing the known ones). ``summary["settings"]`` echoes them.

    Returns:
        The :class:`VoRun`; ``summary`` holds frames tracked, keyframes, lost frames, the
        number of trajectory segments, fps, ms per frame and, when the folder has ground
        truth, ``ate_sim3_m`` (every segment Sim(3)-aligned on its own, errors pooled) and its
        percentage of the trajectory length, the same for the longest segment
        (``ate_longest_segment_m``) and the completeness over all frames.

    Raises:
        ValueError: Unknown preset, a non-positive ``max_frames``, or a sequence too short to
            initialise (fewer than 2 frames).
    """
    from srvo._srvo import Odometry
    from srvo.data.photometric import PhotometricCalibration
    from srvo.data.sequence import Sequence

    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"--max-frames must be positive, got {max_frames}")
    if vignette_replay_frames < 0:
        raise ValueError(f"vignette_replay_frames must be >= 0, got {vignette_replay_frames}")
    seq = Sequence(sequence)
    try:
        n = len(seq) if max_frames is None else min(len(seq), max_frames)
        if n < 2:
            raise ValueError(f"{sequence}: {n} frame(s); monocular odometry needs at least 2")
        camera = seq.rectifier.output
        overrides: dict[str, Any] = dict(settings or {})
        if impulse_threshold is not None:
            overrides["impulse_threshold"] = float(impulse_threshold)
        config: Any = {"preset": preset, **overrides} if overrides else preset
        odometry = Odometry(camera, config)
        stamps = seq.timestamps_secs
        exposures = seq.exposures_ms
        calibrated_vignette = photometric and seq.photometric.vignette is not None
        calibrated_response = photometric and seq.photometric.inverse_response is not None
        estimate_response = online_response and not calibrated_response
        # Set on replay when the response was estimated: the data layer's pcalib path.
        linearized: PhotometricCalibration | None = None

        def read(index: int, linear: PhotometricCalibration | None) -> NDArray[np.float32]:
            return seq.rectified(index, photometric=photometric, calibration=linear)

        online = None
        if online_vignette and not calibrated_vignette:
            from srvo.response import RESTART_TOLERANCE
            from srvo.vignetting import OnlineVignette

            tolerance = (
                RESTART_TOLERANCE
                if response_restart_tolerance is None
                else response_restart_tolerance
            )
            online = OnlineVignette(
                camera.width, camera.height, camera.k_matrix(), restart_tolerance=tolerance
            )
        statuses: list[str] = []
        ms = np.zeros(n)
        keyframes = 0
        replayed = 0
        passes = 1
        start = time.perf_counter()
        # The next frame is read and rectified on a second thread while the engine (which
        # releases the GIL) tracks this one: reading a 640×480 PNG is a tenth of a frame's
        # time. One frame ahead at most; a read error surfaces at its own frame.
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="srvo-read") as reader:
            pending = reader.submit(read, 0, linearized)
            i = 0
            while i < n:
                image = pending.result()
                if i + 1 < n:
                    pending = reader.submit(read, i + 1, linearized)
                exposure = None if exposures is None else float(exposures[i])
                if online is not None:
                    online.add(i, image, exposure)
                    image = online.correct(image)
                result = odometry.track(image, float(stamps[i]), exposure)
                if online is not None and online.update(odometry, i) and i < vignette_replay_frames:
                    # The map so far was built on uncorrected frames and disagrees with the
                    # corrected ones to come: start again from the first frame, corrected (and
                    # again, linearised with the refined response, when the refit asks).
                    replayed = replayed or i + 1
                    passes += 1
                    lut = online.linearize() if estimate_response else None
                    if lut is not None:
                        linearized = PhotometricCalibration(lut, None)
                    del odometry  # its map goes before the new one is built (peak memory)
                    odometry = Odometry(camera, config)
                    statuses, ms, keyframes = [], np.zeros(n), 0
                    pending = reader.submit(read, 0, linearized)
                    i = 0
                    continue
                statuses.append(result.status)
                ms[i] = result.milliseconds
                keyframes += int(result.is_keyframe)
                if progress and (i % 10 == 0 or i == n - 1):
                    print(
                        f"\r  frame {i + 1}/{n} {result.status:<12} "
                        f"points {result.active_points:5d}",
                        end="",
                        file=sys.stderr,
                        flush=True,
                    )
                i += 1
        wall = time.perf_counter() - start
        if progress:
            print(file=sys.stderr)
        statuses, backfilled = final_statuses(odometry, statuses)
        _, t, poses = odometry.trajectory()
        _, kt, kposes = odometry.keyframes()
        segments = np.asarray(odometry.trajectory_segments(), dtype=np.int64)
        run = VoRun(
            trajectory=trajectory_from_matrices(t, poses),
            keyframes=trajectory_from_matrices(kt, kposes),
            points=odometry.points(),
            statuses=statuses,
            milliseconds=ms,
            segments=segments,
            vignette=None if online is None else online.vignette,
            response=None if online is None or not estimate_response else online.response,
            applied_response=None if online is None else online.applied_response,
        )
        ids, counts = np.unique(segments, return_counts=True)
        run.summary = {
            "sequence": str(sequence),
            "preset": preset,
            "settings": overrides,
            "photometric_calibration": photometric
            and (
                seq.photometric.inverse_response is not None or seq.photometric.vignette is not None
            ),
            "frames": n,
            "frame_size": [camera.width, camera.height],
            "tracked": statuses.count("tracking"),
            "initializing": statuses.count("initializing"),
            "backfilled": backfilled,
            "lost": statuses.count("lost"),
            "segments": len(ids),
            "longest_segment_frames": int(counts.max()) if len(counts) else 0,
            "keyframes": keyframes,
            "points": len(run.points),
            "wall_seconds": wall,
            "fps": n / wall if wall > 0 else float("inf"),
            "ms_per_frame_mean": float(ms.mean()),
            "ms_per_frame_max": float(ms.max()),
            "vignette": vignette_summary(calibrated_vignette, online, replayed),
            "response": response_summary(
                calibrated_response, online if estimate_response else None, passes
            ),
        }
        gt = seq.groundtruth
        if gt is not None and len(run.trajectory) >= 3:
            run.summary.update(ate_summary(gt, run.trajectory, segments))
        return run
    finally:
        seq.close()


def vignette_summary(calibrated: bool, online: Any, replayed: int = 0) -> dict[str, Any]:
    """``summary["vignette"]`` of a run: where its vignetting correction came from (the
    calibration file, an :class:`srvo.vignetting.OnlineVignette`, or none), the estimate, and
    how many first frames ran twice (``replayed_frames``: tracked uncorrected until the
    estimate converged, then again corrected; a third pass for the response is in
    ``summary["response"]``)."""
    if calibrated:
        return {"source": "vignette.png"}
    if online is None:
        return {"source": "none"}
    vignette = online.vignette
    return {
        "source": "online",
        "converged": online.converged,
        "converged_at_frame": online.converged_at,
        "fits": online.fits,
        "replayed_frames": replayed,
        # The vignette of the frames it divided: linearised ones once the response is applied.
        "domain": "linearized" if online.response_applied else "recorded",
        "estimate": None if vignette is None else vignette.to_dict(),
    }


def response_summary(calibrated: bool, online: Any, passes: int = 1) -> dict[str, Any]:
    """``summary["response"]`` of a run: where the response the frames were linearised with
    came from (``pcalib.txt``, ``online``: estimated by :mod:`srvo.response` and applied, or
    ``none``: taken as linear), ``gamma`` (the best ``γ̂`` whenever one was estimated,
    applied or not: the refined one once its refit converged with an estimate),
    ``applied_gamma`` (the one the final pass was linearised with, what ``--response-out``
    writes), ``first_gamma`` (fitted on the recorded frames), ``refined_at_frame`` (where the
    refit converged), ``refit_reason`` (why the refit gave no estimate, so ``gamma`` stayed
    ``first_gamma``: its own unobservable reason, or that it did not converge before the run
    ended; ``None`` when it gave one or none was started), ``passes`` (over the first frames:
    1, 2 when replayed linearised with ``first_gamma``, 3 when again with the refined one)
    and, when no estimate was applied, ``reason``.

    Args:
        calibrated: The folder's ``pcalib.txt`` was applied.
        online: The run's :class:`srvo.vignetting.OnlineVignette` when it estimated the
            response, else ``None``.
        passes: Times the run started from its first frame, the first included.
    """
    if calibrated:
        return {"source": "pcalib.txt"}
    if online is None:
        return {"source": "none", "gamma": None, "reason": "no online estimate was made"}
    estimate = online.response
    if estimate is None:
        reason = "the online vignette did not converge, so no response was fitted"
        return {"source": "none", "gamma": None, "reason": reason}
    first = online.first_response
    assert first is not None  # fitted with the first response, at convergence
    refit = online.refit_response
    if refit is not None:
        refit_reason = refit.reason
    elif online.refining:
        refit_reason = "the refit on the linearised replay did not converge before the run ended"
    else:
        refit_reason = None
    report: dict[str, Any] = {
        "source": "online" if online.response_applied else "none",
        "gamma": estimate.gamma,
        "applied_gamma": online.applied_gamma,
        "first_gamma": first.gamma,
        "refined_at_frame": online.refined_at,
        "refit_reason": refit_reason,
        "passes": passes,
        "estimate": estimate.to_dict(),
    }
    if not online.response_applied:
        report["reason"] = (
            estimate.reason
            if not estimate.observable
            else f"estimated at frame {online.converged_at}, too late to start again "
            "linearised (--vignette-replay-frames)"
        )
    return report


def ate_summary(gt: Any, est: Any, segments: NDArray[np.int64]) -> dict[str, Any]:
    """The segmented ATE keys of the ``srvo vo`` summary (also in ``srvo run``'s metrics).

    Every segment is Sim(3)-aligned on its own (:func:`srvo.eval.segmented_ate`):
    ``ate_sim3_m`` pools their errors and ``ate_percent_of_length`` relates it to the ground
    truth's path length; ``ate_longest_segment_m`` / ``_percent`` are the longest segment's,
    against the path it covers; ``completeness`` is over all frames; ``ate_per_segment_m``
    maps segment id to RMSE. When no segment can be aligned, only ``ate_error`` is set.
    """
    from srvo.eval import path_length, segmented_ate
    from srvo.eval.errors import AlignmentError

    try:
        result = segmented_ate(gt, est, segments, min_completeness=0.0)
    except AlignmentError as error:
        return {"ate_error": str(error)}
    length = path_length(gt.positions)
    rmse = float(result.pooled_rmse)
    longest = result.per_segment.get(result.longest)
    # The longest segment against the ground-truth path it covers.
    longest_length = path_length(longest.gt_positions) if longest is not None else 0.0
    longest_rmse = float(result.longest_rmse)
    return {
        "ate_sim3_m": rmse,
        "ate_percent_of_length": 100.0 * rmse / length if length > 0 else float("nan"),
        "trajectory_length_m": length,
        "ate_pairs": sum(r.pairs for r in result.per_segment.values()),
        "completeness": float(result.completeness),
        "ate_longest_segment_m": longest_rmse,
        "ate_longest_segment_percent": (
            100.0 * longest_rmse / longest_length if longest_length > 0 else float("nan")
        ),
        "ate_per_segment_m": {str(k): float(r.rmse) for k, r in result.per_segment.items()},
    }


def parse_setting(text: str) -> tuple[str, float | int | bool]:
    """``KEY=VALUE`` of ``srvo vo --set``: ``true``/``false`` give a bool, an integer literal
    an int, anything else must parse as a finite float.

    Raises:
        ValueError: No ``=``, an empty key, or a value that is none of those.
    """
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise ValueError(f"expected KEY=VALUE, got {text!r}")
    if raw.lower() in ("true", "false"):
        return key, raw.lower() == "true"
    try:
        return key, int(raw)
    except ValueError:
        pass
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{key}: expected a number or true/false, got {raw!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{key}: expected a finite number, got {raw!r}")
    return key, value


def add_vignette_replay_argument(parser: Any) -> None:
    """``--vignette-replay-frames N`` on ``parser`` (``srvo vo`` and ``srvo run`` share it)."""
    from srvo.cliutil import int_range

    parser.add_argument(
        "--vignette-replay-frames",
        type=int_range(0),
        default=DEFAULT_VIGNETTE_REPLAY_FRAMES,
        metavar="N",
        help="when the online vignette converges before frame N, start again from the first "
        "frame with every frame corrected (default %(default)s; 0: never)",
    )


def add_vo_subcommand(sub: Any) -> None:
    """Adds ``srvo vo`` to the CLI's subparsers."""
    import argparse

    def positive(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
        return v

    def setting(text: str) -> tuple[str, float | int | bool]:
        try:
            return parse_setting(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    p = sub.add_parser("vo", help="monocular odometry over a sequence folder")
    p.add_argument("sequence", type=Path, help="sequence folder (TUM monoVO layout)")
    p.add_argument("--out", type=Path, required=True, help="trajectory to write (TUM)")
    p.add_argument(
        "--preset",
        choices=PRESETS,
        default="default",
        help="default: DSO's preset 0 at the input resolution; fast: DSO's preset 2 (800 "
        "points, 4-6 keyframes, frames reduced to about 424x320 inside the engine)",
    )
    p.add_argument("--max-frames", type=positive, default=None)
    p.add_argument(
        "--no-photometric",
        action="store_true",
        help="ignore the folder's pcalib.txt / vignette.png (run as without calibration files)",
    )
    p.add_argument(
        "--online-vignette",
        action="store_true",
        help="without a vignette.png, estimate the vignetting from the tracked points and "
        "correct the frames once it converges",
    )
    p.add_argument(
        "--vignette-out",
        type=Path,
        default=None,
        help="write the online estimate as a vignette.png-style 16-bit PNG (the vignette of "
        "the frames the run tracked: of frames linearised with the applied gamma when the "
        "response was applied)",
    )
    p.add_argument(
        "--response-out",
        type=Path,
        default=None,
        help="write the gamma response the frames were linearised with (the summary's "
        "applied_gamma) as a pcalib.txt-style inverse response, the model --vignette-out's "
        "vignette belongs to (implies --online-vignette; an error when no response was "
        "applied: unobservable, or estimated too late to start again)",
    )
    add_vignette_replay_argument(p)
    p.add_argument(
        "--impulse-threshold",
        type=float,
        default=None,
        metavar="T",
        help="impulse filter: a pixel more than T (0-255 units) beyond all eight neighbours "
        "is replaced by its 3x3 median (default 40; 0 turns it off)",
    )
    p.add_argument(
        "--set",
        dest="settings",
        type=setting,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one engine setting of the preset (repeatable), e.g. --set huber=12 "
        "--set max_keyframes=8; an unknown key is refused with the list of known ones",
    )
    p.add_argument("--keyframes-out", type=Path, default=None, help="keyframe poses (TUM)")
    p.add_argument("--points-out", type=Path, default=None, help="map points (PLY)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_run_vo)


def _run_vo(args: Any) -> int:
    from srvo.eval import segments_path, write_segments, write_tum
    from srvo.outputs import check_output_file

    outputs = [args.out, segments_path(args.out)]
    extra = (args.keyframes_out, args.points_out, args.vignette_out, args.response_out)
    outputs += [p for p in extra if p]
    for path in outputs:  # before the run: a missing folder must not cost the whole run
        check_output_file(path, inputs=[args.sequence])
    run = run_odometry(
        args.sequence,
        preset=args.preset,
        max_frames=args.max_frames,
        progress=not args.json and sys.stderr.isatty(),
        photometric=not args.no_photometric,
        online_vignette=args.online_vignette
        or args.vignette_out is not None
        or args.response_out is not None,
        vignette_replay_frames=args.vignette_replay_frames,
        impulse_threshold=args.impulse_threshold,
        settings=dict(args.settings),
    )
    if args.vignette_out is not None and run.vignette is None:
        raise ValueError(  # before any output is written
            "no vignette estimate to write (the folder's vignette.png was applied, or too few "
            "frames were tracked to fit one)"
        )
    # The response the tracked frames were linearised with, not a refined one left unapplied
    # (within the restart tolerance of it): --vignette-out's vignette is raised to this one.
    if args.response_out is not None and run.applied_response is None:
        reason = run.summary["response"].get("reason") or "the folder's pcalib.txt was applied"
        raise ValueError(f"no response estimate to write: {reason}")  # before any output
    write_tum(args.out, run.trajectory)
    sidecar = segments_path(args.out)
    write_segments(sidecar, run.trajectory.timestamps_secs, run.segments)
    if args.keyframes_out is not None:
        write_tum(args.keyframes_out, run.keyframes)
    if args.points_out is not None:
        write_ply(args.points_out, run.points)
    if args.vignette_out is not None:
        from srvo.vignetting import write_vignette_estimate

        width, height = run.summary["frame_size"]
        write_vignette_estimate(args.vignette_out, run.vignette, width, height)
    if args.response_out is not None:
        from srvo.response import write_response_estimate

        write_response_estimate(args.response_out, run.applied_response)
    s = run.summary
    if args.json:
        print(json.dumps(s, indent=2, sort_keys=True))
        return 0
    line = (
        f"{args.sequence}: {s['tracked']}/{s['frames']} frames tracked, "
        f"{s['keyframes']} keyframes, {s['lost']} lost, {s['initializing']} initialising, "
        f"{s['segments']} segment{'s' if s['segments'] != 1 else ''}; "
        f"{s['fps']:.1f} frames/s ({s['ms_per_frame_mean']:.1f} ms/frame)"
    )
    print(line)
    if "ate_sim3_m" in s:
        per = " per segment" if s["segments"] > 1 else ""
        print(
            f"  ATE (Sim(3){per}) {1000 * s['ate_sim3_m']:.1f} mm = "
            f"{s['ate_percent_of_length']:.3f} % of {s['trajectory_length_m']:.2f} m over "
            f"{s['ate_pairs']} frames, {100 * s['completeness']:.1f} % complete"
        )
        if s["segments"] > 1:
            print(
                f"  longest segment ({s['longest_segment_frames']} frames): "
                f"{1000 * s['ate_longest_segment_m']:.1f} mm = "
                f"{s['ate_longest_segment_percent']:.3f} % of its path"
            )
    print(f"  trajectory -> {args.out} (segments -> {sidecar})")
    return 0
