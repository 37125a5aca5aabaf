"""The SR → odometry pipeline: ``srvo run`` and :func:`run` (no torch needed).

Frames are read, optionally degraded on the fly (:class:`~srvo.data.degrade.FrameDegrader`),
super-resolved (:class:`srvo.sr.SuperResolver`, onnxruntime), photometrically corrected,
rectified (:mod:`srvo.pipeline.source`) and tracked by :class:`srvo._srvo.Odometry`, SR (on
one or, frame-parallel, several worker threads) and odometry on separate threads joined by small
bounded queues (:mod:`srvo.pipeline.stream`).
"""

from __future__ import annotations

from srvo.pipeline.metrics import trajectory_metrics
from srvo.pipeline.runner import FRAME_COLUMNS, PipelineResult, run, write_frames_csv
from srvo.pipeline.source import (
    NO_SR,
    FrameSource,
    PreparedFrame,
    RawFrame,
    resized_calibration,
)
from srvo.pipeline.stream import DEFAULT_QUEUE_SIZE, FrameRow, StreamTimes, stream_frames

__all__ = [
    "DEFAULT_QUEUE_SIZE",
    "FRAME_COLUMNS",
    "NO_SR",
    "FrameRow",
    "FrameSource",
    "PipelineResult",
    "PreparedFrame",
    "RawFrame",
    "StreamTimes",
    "resized_calibration",
    "run",
    "stream_frames",
    "trajectory_metrics",
    "write_frames_csv",
]
