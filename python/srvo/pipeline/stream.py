"""SR and odometry on two threads joined by a small bounded queue.

The producer thread reads, degrades, super-resolves and rectifies frames
(:meth:`FrameSource.prepare`); the calling thread feeds them to the odometry in order. Both
heavy calls release the GIL (onnxruntime, and the engine through ``run_detached``), so the
stages overlap and the slower one sets the pace. The queue holds at most ``queue_size``
frames, so memory does not grow with the sequence: a frame is dropped as soon as it is
tracked, and what is kept per frame is one small :class:`FrameRow`.

An error on either side stops both: the producer's exception is re-raised in the caller, and
the caller's (or Ctrl-C) tells the producer to stop at its next frame.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from srvo.pipeline.source import FrameSource, PreparedFrame

__all__ = ["DEFAULT_QUEUE_SIZE", "FrameRow", "StreamTimes", "stream_frames"]

DEFAULT_QUEUE_SIZE = 4
"""Frames buffered between SR and odometry: enough to absorb jitter, small enough to stay flat."""

_POLL_SECS = 0.1


@dataclass(frozen=True)
class FrameRow:
    """What ``frames.csv`` records of one frame.

    Attributes:
        index: Frame index.
        timestamp_secs: Frame time.
        status: ``"initializing"``, ``"tracking"`` or ``"lost"`` (the run's final word: a
            frame seen while initialising reads ``"tracking"`` once it was tracked against
            the first keyframe).
        segment: The trajectory segment the frame belongs to (a new one starts each time the
            odometry gives its map up and reinitialises).
        loss_reason: Why a lost frame was lost (``"not_tracked"``, ``"non_finite"``,
            ``"energy_jump"``, ``"too_few_inliers"``), and on the frame that gave the map up
            (status ``"initializing"``, the first of a new segment) why it was; empty for any
            other frame.
        points: Active points after the frame.
        keyframe: Whether it became a keyframe.
        read_ms: Reading and on-the-fly degradation time.
        sr_ms: Super-resolution time.
        prep_ms: Photometric correction and rectification time.
        vo_ms: Odometry time (wall clock around ``Odometry.track``).
        queue_depth: Frames waiting in the queue when this one was taken.
    """

    index: int
    timestamp_secs: float
    status: str
    segment: int
    loss_reason: str
    points: int
    keyframe: bool
    read_ms: float
    sr_ms: float
    prep_ms: float
    vo_ms: float
    queue_depth: int


@dataclass(frozen=True)
class StreamTimes:
    """Wall-clock seconds of a stream: all of it, and the busy time of each stage.

    ``stopped_at``: the frame after which the stream stopped early for a replay (the online
    vignette converged before ``replay_before``), else ``None``.
    """

    wall_secs: float
    producer_secs: float
    sr_secs: float
    vo_secs: float
    stopped_at: int | None = None

    def __add__(self, other: StreamTimes) -> StreamTimes:
        """Two passes over the same frames in one: times add, ``other`` says where it stopped."""
        return StreamTimes(
            self.wall_secs + other.wall_secs,
            self.producer_secs + other.producer_secs,
            self.sr_secs + other.sr_secs,
            self.vo_secs + other.vo_secs,
            other.stopped_at,
        )


class _Failure:
    def __init__(self, error: BaseException) -> None:
        self.error = error


_DONE = object()


def stream_frames(
    source: FrameSource,
    odometry: Any,
    *,
    queue_size: int = DEFAULT_QUEUE_SIZE,
    on_row: Callable[[FrameRow], None] | None = None,
    online_vignette: Any = None,
    replay_before: int = 0,
) -> tuple[list[FrameRow], StreamTimes]:
    """Runs every frame of ``source`` through ``odometry`` (an :class:`srvo._srvo.Odometry`).

    Args:
        source: The frames.
        odometry: The engine, built for ``source.camera``.
        queue_size: Frames buffered between the threads (at least 1).
        on_row: Called with each frame's row as soon as it is tracked (progress).
        online_vignette: An :class:`srvo.vignetting.OnlineVignette` for ``source.camera``:
            it sees every frame, corrects it once converged, and refits from the odometry's
            map after each frame, as in :func:`srvo.vo.run_odometry` (its time counts as the
            odometry's).
        replay_before: When ``online_vignette`` converges on a frame before this one, stop
            there (``times.stopped_at``) so the caller can start again from the first frame,
            corrected, as :func:`srvo.vo.run_odometry` does (0: never stop).

    Returns:
        One row per frame and the timings.

    Raises:
        ValueError: ``queue_size`` < 1.
        Exception: Whatever the producer or the odometry raised.
    """
    if queue_size < 1:
        raise ValueError(f"queue_size must be at least 1, got {queue_size}")
    frames: queue.Queue[object] = queue.Queue(maxsize=queue_size)
    stop = threading.Event()
    producer_busy = [0.0]

    def put(item: object) -> bool:
        while not stop.is_set():
            try:
                frames.put(item, timeout=_POLL_SECS)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for i in range(source.frames):
                if stop.is_set():
                    return
                t0 = time.perf_counter()
                prepared = source.prepare(i)
                producer_busy[0] += time.perf_counter() - t0
                if not put(prepared):
                    return
            put(_DONE)
        except BaseException as error:  # handed to the consumer, which re-raises it
            put(_Failure(error))

    rows: list[FrameRow] = []
    vo_secs = 0.0
    stopped_at: int | None = None
    start = time.perf_counter()
    worker = threading.Thread(target=produce, name="srvo-sr", daemon=True)
    worker.start()
    try:
        while True:
            item = frames.get()
            if item is _DONE:
                break
            if isinstance(item, _Failure):
                raise item.error
            assert isinstance(item, PreparedFrame)
            depth = frames.qsize()
            t0 = time.perf_counter()
            image = item.image
            if online_vignette is not None:
                online_vignette.add(item.index, image)
                image = online_vignette.correct(image)
            result = odometry.track(image, item.timestamp_secs, item.exposure_ms)
            converged = online_vignette is not None and online_vignette.update(odometry, item.index)
            del image
            spent = time.perf_counter() - t0
            vo_secs += spent
            row = FrameRow(
                item.index,
                item.timestamp_secs,
                str(result.status),
                int(result.segment),
                result.loss_reason or "",
                int(result.active_points),
                bool(result.is_keyframe),
                item.read_ms,
                item.sr_ms,
                item.prep_ms,
                1e3 * spent,
                depth,
            )
            rows.append(row)
            if converged and item.index < replay_before:
                stopped_at = item.index
                break
            del item  # the frame goes now, not at the next get
            if on_row is not None:
                on_row(row)
    finally:
        stop.set()
        worker.join()
    wall = time.perf_counter() - start
    sr_secs = sum(r.sr_ms for r in rows) / 1e3
    return rows, StreamTimes(wall, producer_busy[0], sr_secs, vo_secs, stopped_at)
