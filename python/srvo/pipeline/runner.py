"""``srvo.pipeline.run``: frames in, restored and super-resolved, tracked, scored, written.

Outputs of a run folder (written atomically through :class:`srvo.outputs.AtomicDir`, so it
appears complete or not at all):

- ``trajectory.txt``: camera-to-world poses of every tracked frame (TUM);
- ``trajectory.segments.txt``: the trajectory segment of every row of ``trajectory.txt`` (rows
  ``timestamp segment``, :mod:`srvo.eval.segments`), as ``srvo vo`` writes next to its TUM file;
- ``frames.csv``: per frame, status, segment, loss reason, active points, keyframe, read / SR /
  preparation / odometry milliseconds and the queue depth;
- ``metrics.json``: with ground truth only (:mod:`srvo.pipeline.metrics`);
- ``trajectory.png``: the estimate (Sim(3)-aligned when there is ground truth) over the ground
  truth, top view and 3D;
- ``run.json``: the settings, counts and fps (SR, odometry, end to end; wall clock).

Without ground truth the metrics are skipped with a warning and everything else is written.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import logging
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from srvo.data.degrade import DegradeConfig
from srvo.pipeline.metrics import trajectory_metrics
from srvo.pipeline.source import NO_SR, FrameSource
from srvo.pipeline.stream import DEFAULT_QUEUE_SIZE, FrameRow, StreamTimes, stream_frames
from srvo.vo import DEFAULT_VIGNETTE_REPLAY_FRAMES

__all__ = ["FRAME_COLUMNS", "PipelineResult", "run", "write_frames_csv"]

logger = logging.getLogger(__name__)

FRAME_COLUMNS = tuple(FrameRow.__dataclass_fields__)
"""Columns of ``frames.csv``, in order."""


@dataclass
class PipelineResult:
    """What one run produced.

    Attributes:
        trajectory: Poses of the tracked frames (:class:`srvo.eval.Trajectory`).
        segments: ``(N,)`` int64, the trajectory segment of every row of ``trajectory``.
        groundtruth: The sequence's ground truth, if any.
        rows: One :class:`~srvo.pipeline.stream.FrameRow` per frame.
        times: Wall-clock timings.
        summary: Settings, counts and fps (``run.json``).
        metrics: Scores against the ground truth (``None`` without it).
        out: The run folder written, if any.
    """

    trajectory: Any
    groundtruth: Any
    rows: list[FrameRow]
    times: StreamTimes
    summary: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] | None = None
    out: Path | None = None
    segments: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


def _fps(frames: int, secs: float) -> float:
    return frames / secs if secs > 0 else math.inf


def _degrade_config(
    degrade: tuple[int, int] | None, noise: float | None, camera: str | None, seed: int
) -> DegradeConfig | None:
    if degrade is None and noise is None and camera is None:
        return None
    width, height = degrade if degrade is not None else (320, 240)
    return DegradeConfig(width, height, noise, seed, camera=camera or "paper")


def run(
    sequence: str | Path,
    out: str | Path | None = None,
    *,
    sr: str = NO_SR,
    size: tuple[int, int] = (704, 528),
    model: str | Path | None = None,
    preset: str = "default",
    degrade: tuple[int, int] | None = None,
    noise: float | None = None,
    camera: str | None = None,
    seed: int = 0,
    max_frames: int | None = None,
    queue_size: int = DEFAULT_QUEUE_SIZE,
    sr_threads: int = 1,
    sr_workers: int = 1,
    sr_backend: str = "auto",
    sr_precision: str = "auto",
    photometric: bool = True,
    online_vignette: bool = False,
    vignette_replay_frames: int = DEFAULT_VIGNETTE_REPLAY_FRAMES,
    online_response: bool = True,
    overwrite: bool = False,
    plot: bool = True,
    progress: bool = False,
) -> PipelineResult:
    """Runs SR → odometry over a sequence, streaming (SR and odometry on separate threads).

    Args:
        sequence: A TUM monoVO sequence folder (clean, or already degraded).
        out: Run folder to write (``None``: write nothing, return the result).
        sr: SR method (:data:`srvo.sr.METHODS`) or ``"none"``.
        size: SR output ``(width, height)``.
        model: An ONNX model file (``sr="onnx"``, or instead of a shipped model).
        preset: Odometry preset, ``"default"`` or ``"fast"``.
        degrade: Degrade on the fly to this ``(width, height)`` first (as ``srvo degrade``).
        noise: Salt-and-pepper fraction of the on-the-fly degradation (default: the preset's).
        camera: Camera-model preset of the on-the-fly degradation (default ``"paper"``). Any of
            ``degrade``, ``noise``, ``camera`` turns it on; the size defaults to 320×240.
        seed: Seed of the on-the-fly degradation.
        max_frames: Only the first ``max_frames`` frames.
        queue_size: Frames buffered between SR and odometry.
        sr_threads: Intra-op threads of each SR session.
        sr_workers: Frames super-resolved at once, each worker thread on its own SR session
            (:mod:`srvo.pipeline.stream`; the same bytes as one worker, for the memory of one
            more session and CPU taken from the odometry).
        sr_backend: SR backend (``"auto"`` measures at load time; name one to repeat a run
            exactly in another process, see :class:`FrameSource`).
        sr_precision: SR precision (:data:`srvo.sr.SR_PRECISIONS`).
        photometric: Apply the photometric calibration (the folder's files, or the on-the-fly
            camera model's); ``False`` runs as a camera without calibration files.
        online_vignette: When no vignette is applied, estimate it from the tracked points
            (:class:`srvo.vignetting.OnlineVignette`, as ``srvo vo --online-vignette``) and
            correct the frames the odometry sees once it has converged; ``summary["vignette"]``
            reports it.
        vignette_replay_frames: Start again from the first frame, corrected, when the
            estimate converges before this frame (as :func:`srvo.vo.run_odometry`; the frames
            up to it are read, super-resolved and tracked twice, and the timings count both
            passes). 0: never.
        online_response: With the online vignette and no inverse response applied, also
            estimate a gamma response and linearise the frames (after SR) when the run starts
            again, as :func:`srvo.vo.run_odometry`; ``summary["response"]`` reports it.
        overwrite: Replace an existing run folder srvo wrote.
        plot: Write ``trajectory.png``.
        progress: Log progress every 50 frames (``logging.INFO``).

    Returns:
        The :class:`PipelineResult`.

    Raises:
        OutputExistsError / UnsafeOutputError: ``out`` exists or is unsafe (checked first).
        FileNotFoundError / SequenceFormatError: A missing or malformed sequence.
        ModelLoadError: A corrupt model file (before any frame is processed).
        ValueError: Bad settings (unknown preset or method, a size the model cannot serve,
            ``sr_workers`` < 1, fewer than 2 frames).
    """
    from srvo._srvo import Odometry
    from srvo.data.photometric import PhotometricCalibration
    from srvo.outputs import AtomicDir
    from srvo.vo import (
        PRESETS,
        final_statuses,
        response_summary,
        trajectory_from_matrices,
        vignette_summary,
    )

    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    if vignette_replay_frames < 0:
        raise ValueError(f"vignette_replay_frames must be >= 0, got {vignette_replay_frames}")
    staging = None
    if out is not None:
        inputs = [Path(sequence)] + ([Path(model)] if model is not None else [])
        staging = AtomicDir(out, kind="run", inputs=inputs, overwrite=overwrite)
    try:
        source = FrameSource(
            sequence,
            sr=sr,
            size=size,
            model=model,
            degrade=_degrade_config(degrade, noise, camera, seed),
            sr_threads=sr_threads,
            sr_workers=sr_workers,
            sr_backend=sr_backend,
            sr_precision=sr_precision,
            max_frames=max_frames,
            photometric=photometric,
        )
        try:
            if source.frames < 2:
                raise ValueError(
                    f"{sequence}: {source.frames} frame(s); monocular odometry needs at least 2"
                )
            calibrated_vignette = source.photometric.vignette is not None
            calibrated_response = source.photometric.inverse_response is not None
            estimate_response = online_response and not calibrated_response
            # The map's marginalised points are 12 bytes each and grow with the sequence; the
            # pipeline outputs no map, so it keeps them only for the online vignette's fits.
            config: dict[str, float | int | bool | str] = {
                "preset": preset,
                "keep_map_points": online_vignette and not calibrated_vignette,
            }
            odometry = Odometry(source.camera, config)
            online = None
            if online_vignette and not calibrated_vignette:
                from srvo.vignetting import OnlineVignette

                cam = source.camera
                online = OnlineVignette(cam.width, cam.height, cam.k_matrix())

            def report(row: FrameRow) -> None:
                if progress and (row.index % 50 == 0 or row.index == source.frames - 1):
                    logger.info(
                        "frame %d/%d %s, %d points, queue %d",
                        row.index + 1,
                        source.frames,
                        row.status,
                        row.points,
                        row.queue_depth,
                    )

            times = StreamTimes(0.0, 0.0, 0.0, 0.0)  # every pass's times add up
            replayed, passes = 0, 0
            while True:  # a pass stopped for a replay starts again: see srvo.vo.run_odometry
                passes += 1
                rows, pass_times = stream_frames(
                    source,
                    odometry,
                    queue_size=queue_size,
                    on_row=report,
                    online_vignette=online,
                    replay_before=vignette_replay_frames,
                )
                times = times + pass_times
                if pass_times.stopped_at is None:
                    break
                replayed = replayed or pass_times.stopped_at + 1
                lut = online.linearize() if online is not None and estimate_response else None
                if lut is not None:  # the data layer's pcalib path, after SR
                    source.photometric = PhotometricCalibration(lut, source.photometric.vignette)
                del odometry  # its map goes before the new one is built (peak memory)
                odometry = Odometry(source.camera, config)
            final, backfilled = final_statuses(odometry, [r.status for r in rows])
            frame_segments = list(odometry.segments())
            rows = [
                dataclasses.replace(r, status=s, segment=int(g))
                for r, s, g in zip(rows, final, frame_segments, strict=True)
            ]
            _, stamps, poses = odometry.trajectory()
            trajectory = trajectory_from_matrices(stamps, poses)
            segments = np.asarray(odometry.trajectory_segments(), dtype=np.int64)
            groundtruth = source.sequence.groundtruth
            summary = _summary(sequence, source, rows, times, preset, sr, size, queue_size)
            summary["backfilled"] = backfilled
            summary["vignette"] = vignette_summary(calibrated_vignette, online, replayed)
            summary["response"] = response_summary(
                calibrated_response, online if estimate_response else None, passes
            )
            ids, counts = np.unique(segments, return_counts=True)
            summary["segments"] = len(ids)
            summary["longest_segment_frames"] = int(counts.max()) if len(counts) else 0
        finally:
            source.close()
        result = PipelineResult(trajectory, groundtruth, rows, times, summary, segments=segments)
        if groundtruth is not None:
            if max_frames is not None and max_frames < len(groundtruth):
                groundtruth = groundtruth.select(_first_frames(groundtruth, rows))
                result.groundtruth = groundtruth
            result.metrics = trajectory_metrics(groundtruth, trajectory, segments=segments)
        else:
            logger.warning("%s has no ground truth: metrics skipped", sequence)
        if staging is not None:
            _write(staging.staging, result, plot=plot)
            staging.commit()
            result.out = Path(out) if out is not None else None
        return result
    except BaseException:
        if staging is not None:
            staging.abort()
        raise


def _first_frames(groundtruth: Any, rows: list[FrameRow]) -> Any:
    last = rows[-1].timestamp_secs if rows else -math.inf
    return np.flatnonzero(groundtruth.timestamps_secs <= last + 1e-6)


def _summary(
    sequence: str | Path,
    source: FrameSource,
    rows: list[FrameRow],
    times: StreamTimes,
    preset: str,
    sr: str,
    size: tuple[int, int],
    queue_size: int,
) -> dict[str, Any]:
    n = len(rows)
    statuses = [r.status for r in rows]
    degrade = source.degrader.config if source.degrader is not None else None
    camera = source.camera
    return {
        "sequence": str(sequence),
        "sr": sr,
        "sr_model": None if source.model_path is None else str(source.model_path),
        "sr_backend": source.sr_backend,
        "sr_precision": source.sr_precision,
        "input_size": list(source.input_size),
        "sr_size": list(size) if sr != NO_SR else None,
        "odometry_size": [camera.width, camera.height],
        "degrade": None if degrade is None else asdict(degrade),
        "preset": preset,
        "queue_size": queue_size,
        "sr_threads": source.sr_threads if sr != NO_SR else None,
        "sr_workers": source.sr_workers,
        "frames": n,
        "tracked": statuses.count("tracking"),
        "initializing": statuses.count("initializing"),
        "lost": statuses.count("lost"),
        "keyframes": sum(r.keyframe for r in rows),
        "wall_secs": times.wall_secs,
        "fps_end_to_end": _fps(n, times.wall_secs),
        "fps_sr": _fps(n, times.sr_secs) if sr != NO_SR else None,
        "fps_producer": _fps(n, times.producer_secs),
        "fps_odometry": _fps(n, times.vo_secs),
        "sr_ms_mean": 1e3 * times.sr_secs / n if n else math.nan,
        "vo_ms_mean": 1e3 * times.vo_secs / n if n else math.nan,
        "queue_depth_max": max((r.queue_depth for r in rows), default=0),
        "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def write_frames_csv(rows: list[FrameRow], path: str | Path) -> None:
    """Writes ``frames.csv`` (columns :data:`FRAME_COLUMNS`, milliseconds to 0.001)."""
    from srvo.outputs import atomic_write_text

    with io.StringIO(newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(FRAME_COLUMNS)
        for r in rows:
            writer.writerow(
                [
                    r.index,
                    f"{r.timestamp_secs:.9f}",
                    r.status,
                    r.segment,
                    r.loss_reason,
                    r.points,
                    int(r.keyframe),
                    f"{r.read_ms:.3f}",
                    f"{r.sr_ms:.3f}",
                    f"{r.prep_ms:.3f}",
                    f"{r.vo_ms:.3f}",
                    r.queue_depth,
                ]
            )
        atomic_write_text(path, handle.getvalue())


def _write(folder: Path, result: PipelineResult, *, plot: bool) -> None:
    from srvo.eval import segments_path, write_segments, write_tum
    from srvo.outputs import atomic_write_json

    write_tum(folder / "trajectory.txt", result.trajectory)
    write_segments(
        segments_path(folder / "trajectory.txt"),
        result.trajectory.timestamps_secs,
        result.segments,
    )
    write_frames_csv(result.rows, folder / "frames.csv")
    if result.metrics is not None:
        atomic_write_json(folder / "metrics.json", result.metrics)
    atomic_write_json(folder / "run.json", result.summary)
    if plot:
        save_trajectory_plot(result, folder / "trajectory.png")


def save_trajectory_plot(result: PipelineResult, path: Path) -> bool:
    """Writes the trajectory figure; returns ``False`` (and writes nothing) with < 2 poses."""
    from srvo.eval.plots import trajectory_figure

    est = result.trajectory
    if len(est) < 2:
        logger.warning("%d pose(s): no trajectory plot", len(est))
        return False
    label = f"{result.summary['sr']} ({result.summary['tracked']}/{result.summary['frames']})"
    gt = result.groundtruth
    title = f"{Path(result.summary['sequence']).name}: odometry on {result.summary['sr']} frames"
    metrics = result.metrics or {}
    if math.isfinite(metrics.get("ate_rmse_m", math.nan)):
        per = " per segment" if metrics.get("segments", 1) > 1 else ""
        title += f", ATE {metrics['ate_rmse_m']:.4f} m (Sim(3){per})"
    if gt is not None:
        figure = trajectory_figure(
            gt.positions,
            _aligned_segments(gt, est, result.segments, label),
            plane="xy",
            title=title,
        )
    else:
        from matplotlib.figure import Figure

        figure = Figure(figsize=(6.0, 5.0), layout="constrained")
        ax = figure.add_subplot(1, 1, 1)
        ax.plot(est.positions[:, 0], est.positions[:, 2], label=f"{label}, no ground truth")
        ax.plot(est.positions[0, 0], est.positions[0, 2], "ko", label="start")
        ax.set_xlabel("x (odometry units)")
        ax.set_ylabel("z (odometry units)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="best", fontsize="small")
        figure.suptitle(title)
    figure.savefig(path, dpi=120)
    return True


def _aligned_segments(
    gt: Any, est: Any, segments: NDArray[np.int64], label: str
) -> dict[str, NDArray[np.float64]]:
    """Label → positions, every segment Sim(3)-aligned on its own (raw where it cannot be)."""
    from srvo.eval import AlignmentError, AssociationError, ate

    ids = segments if len(segments) == len(est) else np.zeros(len(est), dtype=np.int64)
    unique = np.unique(ids)
    out: dict[str, NDArray[np.float64]] = {}
    for segment in unique:
        rows = np.flatnonzero(ids == segment).astype(np.intp)
        part = est if len(unique) == 1 else est.select(rows)
        name = label if len(unique) == 1 else f"{label}, segment {segment}"
        try:
            aligned = ate(gt, part, align_method="sim3", min_completeness=0.0)
            out[name] = aligned.alignment.apply_to_positions(part.positions)
        except (AlignmentError, AssociationError, ValueError):
            out[f"{name} (not aligned)"] = part.positions
    return out
