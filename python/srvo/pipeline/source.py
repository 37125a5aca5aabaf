"""The frames the odometry sees: read, optionally degraded on the fly, super-resolved, corrected.

One :class:`FrameSource` per run. For frame ``i`` it does, in this order:

1. read the raw 8-bit frame of the sequence;
2. with a :class:`~srvo.data.degrade.DegradeConfig`, record it through the camera model
   (:class:`~srvo.data.degrade.FrameDegrader`, the same bytes ``srvo degrade`` writes);
3. with an SR method, super-resolve it to ``size`` (:class:`srvo.sr.SuperResolver`);
4. apply the photometric calibration of those frames (``I = G⁻¹[raw] / V``, DSO's rule, see
   :mod:`srvo.data.photometric`): the vignette is resampled to the SR size with the same
   crop-resize plan as the intrinsics, the inverse response is pointwise and carries over;
5. rectify to the pinhole output the odometry tracks.

Steps 1–2 are :meth:`FrameSource.read`, steps 3–5 :meth:`FrameSource.finish`. With
``sr_workers`` > 1 the source holds that many SR sessions, one per worker thread of
:func:`srvo.pipeline.stream_frames` (an OpenVINO infer request must not be shared between
threads): ``finish`` may run on several threads at once, each passing its own ``worker`` (the
correction and the rectifier keep no state). ``read`` must not (the archives and the degrader's
lazy caches are not guarded); the stream calls it one frame at a time in frame order, as with
one worker. Every session runs the same file on the same backend with the same settings, so a
frame's SR bytes do not depend on which worker made them.

The intrinsics of SR frames follow the data layer's resize rule (``cx' = (cx + 0.5)·s − 0.5``,
:func:`srvo.data.degrade.plan_resize` with ``"stretch"``, as ``srvo sr`` writes them), so a
pipeline run equals ``srvo sr`` followed by ``srvo vo`` on the written folder.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Camera, Rectifier
from srvo.data.camera_file import CameraCalibration
from srvo.data.degrade import DegradeConfig, FrameDegrader, plan_resize
from srvo.data.photometric import PhotometricCalibration
from srvo.data.sequence import Sequence

__all__ = ["NO_SR", "FrameSource", "PreparedFrame", "RawFrame", "resized_calibration"]

NO_SR = "none"
"""The ``sr`` value that feeds the frames to the odometry as they are."""


@dataclass(frozen=True)
class RawFrame:
    """One frame as read (and degraded), before SR: what :meth:`FrameSource.read` returns.

    Attributes:
        index: Frame index in the sequence.
        image: ``(h, w)`` uint8 raw frame.
        exposure_ms: Its exposure, when the frames report one.
        read_ms: Reading (and degrading) time.
    """

    index: int
    image: NDArray[np.uint8]
    exposure_ms: float | None
    read_ms: float


@dataclass(frozen=True)
class PreparedFrame:
    """One frame ready for the odometry.

    Attributes:
        index: Frame index in the sequence.
        timestamp_secs: Its timestamp.
        exposure_ms: Its exposure, when the frames report one.
        image: ``(H, W)`` float32 rectified, photometrically corrected frame.
        read_ms: Reading (and degrading) time.
        sr_ms: Super-resolution time (0 without SR).
        prep_ms: Photometric correction and rectification time.
    """

    index: int
    timestamp_secs: float
    exposure_ms: float | None
    image: NDArray[np.float32]
    read_ms: float
    sr_ms: float
    prep_ms: float


def resized_calibration(
    calibration: CameraCalibration,
    photometric: PhotometricCalibration,
    width: int,
    height: int,
) -> tuple[CameraCalibration, PhotometricCalibration]:
    """Calibration and photometric calibration of frames resized to ``width × height``.

    The whole frame is resampled (``"stretch"``, as SR does); the rectified output keeps its
    proportion of the raw frame.
    """
    cam = calibration.camera
    plan = plan_resize(cam.width, cam.height, width, height, "stretch")
    camera = plan.camera(cam)
    vignette = photometric.vignette
    if vignette is not None:
        vignette = np.clip(plan.apply(vignette), 1e-6, None)
        vignette = (vignette / vignette.max()).astype(np.float32)
    resized_photometric = PhotometricCalibration(photometric.inverse_response, vignette)
    if calibration.output == "none":
        return CameraCalibration(camera, "none", width, height), resized_photometric
    sx, sy = width / cam.width, height / cam.height
    out_w = max(1, round(calibration.output_width * sx))
    out_h = max(1, round(calibration.output_height * sy))
    output = calibration.output
    if isinstance(output, Camera):
        output = output.scaled(out_w / output.width, out_h / output.height, out_w, out_h)
    return CameraCalibration(camera, output, out_w, out_h), resized_photometric


class FrameSource:
    """The frames of one sequence as the odometry of a run sees them (module docstring).

    Args:
        sequence: The sequence folder (TUM monoVO layout).
        sr: An SR method of :data:`srvo.sr.METHODS`, or ``"none"``.
        size: SR output ``(width, height)``.
        model: An ONNX file (for ``sr="onnx"`` or to replace a shipped model).
        degrade: Degrade on the fly first (``None``: use the frames as they are).
        sr_threads: Intra-op threads of each SR session.
        sr_backend: SR backend (``"auto"``, ``"onnxruntime"``, ``"openvino"``; see
            :mod:`srvo.sr.backends`). ``"auto"`` times the installed backends when the model
            loads, so two processes can choose differently when they are close; naming one
            makes a run repeatable across processes.
        sr_precision: SR precision (:data:`srvo.sr.SR_PRECISIONS`: ``"bf16"`` runs OpenVINO's
            bf16 hint, within 0.05 dB of fp32 for every shipped model in
            ``bench/results/sr_table1.md``).
        sr_workers: SR sessions to hold, one per worker thread that may call :meth:`finish`
            at once (each a copy of the model in memory).
        max_frames: Use only the first ``max_frames`` frames.
        photometric: Apply the photometric calibration (the folder's ``pcalib.txt`` /
            ``vignette.png``, or the on-the-fly camera model's); ``False`` runs as a camera
            without calibration files.

    The SR model is loaded here (``resolvers``: one :class:`srvo.sr.SuperResolver` per worker,
    none without SR), so a missing or corrupt model file fails before any frame is read.

    Raises:
        FileNotFoundError / SequenceFormatError: A missing or malformed sequence.
        ModelLoadError / FileNotFoundError: A corrupt or missing model file.
        ValueError: Bad settings, or an SR model that cannot produce ``size`` from these frames.
    """

    def __init__(
        self,
        sequence: str | Path,
        *,
        sr: str = NO_SR,
        size: tuple[int, int] = (704, 528),
        model: str | Path | None = None,
        degrade: DegradeConfig | None = None,
        sr_threads: int = 1,
        sr_workers: int = 1,
        sr_backend: str = "auto",
        sr_precision: str = "auto",
        max_frames: int | None = None,
        photometric: bool = True,
    ) -> None:
        from srvo.sr import SuperResolver

        if max_frames is not None and max_frames < 1:
            raise ValueError(f"max_frames must be positive, got {max_frames}")
        if sr_workers < 1:
            raise ValueError(f"sr_workers must be at least 1, got {sr_workers}")
        self.sr_threads = sr_threads
        self.sr_workers = sr_workers
        self.sequence = Sequence(sequence)
        try:
            seq = self.sequence
            self.degrader = FrameDegrader(seq, degrade) if degrade is not None else None
            calibration = seq.calibration if self.degrader is None else self.degrader.calibration
            calibration_files = seq.photometric
            if self.degrader is not None:
                calibration_files = self.degrader.photometric or PhotometricCalibration(None, None)
            if not photometric:
                calibration_files = PhotometricCalibration(None, None)
            self.input_size = (calibration.camera.width, calibration.camera.height)
            self.resolvers: list[Any] = []
            self.sr_backend: str | None = None  # what "auto" chose, for run.json
            self.sr_precision: str | None = None  # what ran: fp32, int8 (the file) or bf16
            if sr != NO_SR:
                first = SuperResolver(
                    sr,
                    size=size,
                    model=model,
                    threads=sr_threads,
                    backend=sr_backend,
                    precision=sr_precision,
                )
                model_file = first.model_for(self.input_size)  # fails early on a bad size
                self.model_path = None if model_file is None else model_file.path
                # The other workers' sessions: the backend the first one chose (so the same
                # bytes), each loaded now rather than on its first frame.
                backend = "auto" if model_file is None else model_file.backend
                self.sr_backend = None if model_file is None else model_file.backend
                self.sr_precision = None if model_file is None else model_file.precision
                self.resolvers = [first]
                for _ in range(sr_workers - 1):
                    resolver = SuperResolver(
                        sr,
                        size=size,
                        model=model,
                        threads=sr_threads,
                        backend=backend,
                        precision=sr_precision,
                    )
                    resolver.model_for(self.input_size)
                    self.resolvers.append(resolver)
                calibration, calibration_files = resized_calibration(
                    calibration, calibration_files, *size
                )
            else:
                self.model_path = None
            self.sr = sr
            self.calibration = calibration
            self.photometric = calibration_files
            self.rectifier: Rectifier = calibration.rectifier()
            exposures = seq.exposures_ms
            if self.degrader is not None and not self.degrader.reports_exposure:
                exposures = None
            self._reports_exposure = exposures is not None
            n = len(seq)
            self.frames = n if max_frames is None else min(n, max_frames)
        except BaseException:
            self.sequence.close()
            raise

    @property
    def camera(self) -> Camera:
        """The pinhole camera of the frames the odometry tracks."""
        return self.rectifier.output

    def read(self, i: int) -> RawFrame:
        """Frame ``i`` read and degraded (steps 1–2); one call at a time (module docstring)."""
        seq = self.sequence
        t0 = time.perf_counter()
        exposure: float | None = None
        if self.degrader is not None:
            raw, exposure = self.degrader.apply(i)
        else:
            raw = seq.frame(i)
            if seq.exposures_ms is not None:
                exposure = float(seq.exposures_ms[i])
        read_ms = 1e3 * (time.perf_counter() - t0)
        return RawFrame(i, raw, exposure if self._reports_exposure else None, read_ms)

    def finish(self, frame: RawFrame, *, worker: int = 0) -> PreparedFrame:
        """``frame`` super-resolved, corrected and rectified (steps 3–5) on the SR session of
        ``worker``; threads calling at once must pass different workers.

        Raises:
            ValueError: ``worker`` is not in ``[0, sr_workers)``.
        """
        if not 0 <= worker < self.sr_workers:
            raise ValueError(f"worker must be in [0, {self.sr_workers}), got {worker}")
        raw = frame.image
        t1 = time.perf_counter()
        if self.resolvers:
            raw = self.resolvers[worker](raw)
        t2 = time.perf_counter()
        image: NDArray[np.float32] = self.rectifier.rectify(self.photometric.correct(raw))
        t3 = time.perf_counter()
        return PreparedFrame(
            frame.index,
            float(self.sequence.timestamps_secs[frame.index]),
            frame.exposure_ms,
            image,
            frame.read_ms,
            1e3 * (t2 - t1),
            1e3 * (t3 - t2),
        )

    def prepare(self, i: int, *, worker: int = 0) -> PreparedFrame:
        """Frame ``i``, read, degraded, super-resolved, corrected and rectified."""
        return self.finish(self.read(i), worker=worker)

    def close(self) -> None:
        """Releases the sequence's open archives."""
        self.sequence.close()
