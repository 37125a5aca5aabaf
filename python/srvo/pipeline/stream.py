"""SR and odometry on separate threads joined by small bounded queues.

The producer thread reads, degrades, super-resolves and rectifies frames
(:meth:`FrameSource.prepare`); the calling thread feeds them to the odometry in order. Both
heavy calls release the GIL (onnxruntime and OpenVINO, and the engine through
``run_detached``), so the stages overlap and the slower one sets the pace. The queue holds at
most ``queue_size`` frames, so memory does not grow with the sequence: a frame is dropped as
soon as it is tracked, and what is kept per frame is one small :class:`FrameRow`.

SR is the slow stage, and one session scales poorly with intra-op threads (the ``fast`` model
at 320×240: 78 ms a frame on one thread, 57 on two, ``bench/results/pipeline.md``), so
``sr_workers`` > 1 runs that many producers, frame-parallel: worker ``k`` takes frames ``k``,
``k + n``, ``k + 2n``, … and owns the source's SR session ``k`` (an OpenVINO infer request is
not thread-safe). Reading and degrading stay sequential: a worker reads frame ``i`` only after
frame ``i - 1`` was read, under one lock, so the source is read in the same order as with one
producer. Each worker has its own queue of ``ceil(queue_size / n)`` frames and the consumer
takes frame ``i`` from worker ``i mod n``, so the odometry sees the frames in order, exactly
the bytes one producer would give, and at most ``queue_size + 2n`` frames are alive at once
(queued, in SR, tracked). With one worker this is the single producer above.

An error on any side stops all: a producer's exception is re-raised in the caller when the
consumer reaches that frame (after the frames before it were tracked, as with one producer), and
the caller's (or Ctrl-C, or the stop for a replay) tells every producer to stop at its next
frame; all are joined before :func:`stream_frames` returns.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from srvo.pipeline.source import FrameSource, PreparedFrame, RawFrame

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
        queue_depth: Frames waiting in the queues (of every SR worker) when this one was
            taken.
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

    ``producer_secs`` adds up the busy time of every SR worker (reading, SR and preparation),
    so with several workers it can exceed ``wall_secs``. ``stopped_at``: the frame after which
    the stream stopped early for a replay (the online vignette converged before
    ``replay_before``), else ``None``.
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
    sr_workers: int | None = None,
    on_row: Callable[[FrameRow], None] | None = None,
    online_vignette: Any = None,
    replay_before: int = 0,
) -> tuple[list[FrameRow], StreamTimes]:
    """Runs every frame of ``source`` through ``odometry`` (an :class:`srvo._srvo.Odometry`).

    Args:
        source: The frames.
        odometry: The engine, built for ``source.camera``.
        queue_size: Frames buffered between SR and odometry (at least 1; rounded up to a
            multiple of ``sr_workers``).
        sr_workers: Producer threads, each on its own SR session of ``source`` (module
            docstring); ``None``: one per session, ``source.sr_workers``.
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
        ValueError: ``queue_size`` < 1, or ``sr_workers`` not in ``[1, source.sr_workers]``.
        Exception: Whatever a producer or the odometry raised.
    """
    workers = source.sr_workers if sr_workers is None else sr_workers
    if queue_size < 1:
        raise ValueError(f"queue_size must be at least 1, got {queue_size}")
    if not 1 <= workers <= source.sr_workers:
        raise ValueError(
            f"sr_workers must be between 1 and the source's {source.sr_workers} SR "
            f"session(s), got {workers}"
        )
    boxes: list[queue.Queue[object]] = [
        queue.Queue(maxsize=math.ceil(queue_size / workers)) for _ in range(workers)
    ]
    stop = threading.Event()
    producer_busy = [0.0] * workers
    turnstile = threading.Condition()
    next_read = [0]  # the frame the turnstile lets read next

    def put(box: queue.Queue[object], item: object) -> bool:
        while not stop.is_set():
            try:
                box.put(item, timeout=_POLL_SECS)
                return True
            except queue.Full:
                continue
        return False

    def read(i: int) -> RawFrame | None:
        """Frame ``i`` once frame ``i - 1`` was read (``None``: stopped while waiting)."""
        with turnstile:
            while next_read[0] != i:
                if stop.is_set():
                    return None
                turnstile.wait(_POLL_SECS)
            try:
                return source.read(i)
            finally:
                next_read[0] += 1
                turnstile.notify_all()

    def produce(worker: int) -> None:
        box = boxes[worker]
        try:
            for i in range(worker, source.frames, workers):
                if stop.is_set():
                    return
                raw = read(i)
                if raw is None:
                    return
                t0 = time.perf_counter()
                prepared = source.finish(raw, worker=worker)
                producer_busy[worker] += raw.read_ms / 1e3 + time.perf_counter() - t0
                del raw
                if not put(box, prepared):
                    return
            put(box, _DONE)
        except BaseException as error:  # handed to the consumer, which re-raises it
            put(box, _Failure(error))

    rows: list[FrameRow] = []
    vo_secs = 0.0
    stopped_at: int | None = None
    start = time.perf_counter()
    threads = [
        threading.Thread(
            target=produce,
            args=(k,),
            name="srvo-sr" if workers == 1 else f"srvo-sr-{k}",
            daemon=True,
        )
        for k in range(workers)
    ]
    try:
        for thread in threads:
            thread.start()
        while True:
            item = boxes[len(rows) % workers].get()
            if item is _DONE:
                break
            if isinstance(item, _Failure):
                raise item.error
            assert isinstance(item, PreparedFrame) and item.index == len(rows)
            depth = sum(box.qsize() for box in boxes)
            t0 = time.perf_counter()
            image = item.image
            if online_vignette is not None:
                online_vignette.add(item.index, image, item.exposure_ms)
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
        for thread in threads:
            if thread.ident is not None:  # started
                thread.join()
    wall = time.perf_counter() - start
    sr_secs = sum(r.sr_ms for r in rows) / 1e3
    return rows, StreamTimes(wall, sum(producer_busy), sr_secs, vo_secs, stopped_at)
