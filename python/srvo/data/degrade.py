"""``srvo degrade``: a sequence as a low-cost camera would record it.

By default this is the reference paper's degradation (the ``paper`` preset of
:mod:`srvo.data.camera_model`): each raw frame is resampled to the target size (antialiased
bicubic, see :mod:`srvo.data.resize`), rounded to 8 bits, and salt-and-pepper noise replaces an
exact fraction of its pixels (half with 0, half with 255). Other presets add motion blur,
rolling shutter, vignetting, exposure drift, sensor noise, a response curve and JPEG. Intrinsics
follow the pixel-centre rule ``cx' = (cx + 0.5)·s − 0.5``; times, ground truth and the source's
photometric calibration carry over (or the camera model's true vignette / response replace it);
every parameter is recorded in ``degrade.json``.

Aspect ratio: with ``aspect="crop"`` (default) the frame is first centre-cropped to the target
aspect ratio, so pixels stay square (1280×1024 → crop 1280×960 → ×0.55 → 704×528);
``aspect="stretch"`` scales the axes independently.

Random stages draw from ``default_rng([seed, frame_index, stage])``: the same seed gives the same
bytes whatever order or subset of frames is processed.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration
from srvo.data.camera_model.motion import camera_rays, image_velocity
from srvo.data.camera_model.pipeline import CameraModel, CropResize, FrameContext
from srvo.data.camera_model.presets import CameraModelConfig, preset
from srvo.data.camera_model.sensor import salt_and_pepper
from srvo.data.layouts import copy_groundtruth
from srvo.data.photometric import PhotometricCalibration
from srvo.data.sequence import Sequence, SequenceWriter, source_frame_name
from srvo.limits import check_image_size
from srvo.outputs import check_output

__all__ = [
    "ASPECT_RULES",
    "CropResize",
    "DegradeConfig",
    "DegradeSummary",
    "FrameDegrader",
    "degrade_sequence",
    "plan_resize",
    "salt_and_pepper",
]

ASPECT_RULES = ("crop", "stretch")


def plan_resize(
    in_width: int, in_height: int, width: int, height: int, aspect: str = "crop"
) -> CropResize:
    """How a ``in_width × in_height`` frame becomes ``width × height`` under ``aspect``.

    Raises:
        ValueError: Unknown rule or non-positive sizes.
    """
    if aspect not in ASPECT_RULES:
        raise ValueError(f"aspect must be one of {ASPECT_RULES}, got {aspect!r}")
    if min(in_width, in_height, width, height) < 1:
        raise ValueError(f"sizes must be positive, got {in_width}x{in_height} -> {width}x{height}")
    crop_w, crop_h = in_width, in_height
    if aspect == "crop":
        if in_width * height > width * in_height:  # source is wider: crop columns
            crop_w = round(in_height * width / height)
        else:
            crop_h = round(in_width * height / width)
    left, top = (in_width - crop_w) // 2, (in_height - crop_h) // 2
    return CropResize(left, top, crop_w, crop_h, width, height)


@dataclass(frozen=True)
class DegradeConfig:
    """The degradation.

    Attributes:
        width: Output (sensor) width.
        height: Output (sensor) height.
        noise: Salt-and-pepper fraction; ``None`` keeps the preset's (the paper's 0.004).
        seed: Seeds every random stage.
        aspect: ``"crop"`` or ``"stretch"``.
        antialias: Antialias the bicubic kernel when downscaling.
        camera: Camera-model preset (see :data:`srvo.data.camera_model.PRESETS`).
        report_exposure: Write the true exposure to ``times.txt`` (``True``) or none
            (``False``); ``None`` keeps the preset's choice.
    """

    width: int
    height: int
    noise: float | None = None
    seed: int = 0
    aspect: str = "crop"
    antialias: bool = True
    camera: str = "paper"
    report_exposure: bool | None = None

    def camera_model_config(self) -> CameraModelConfig:
        """The preset with the overrides applied."""
        config = preset(self.camera)
        if self.noise is not None:
            config = config.replace(salt_pepper=self.noise)
        if self.report_exposure is not None:
            config = config.replace(report_exposure=self.report_exposure)
        return config


@dataclass(frozen=True)
class DegradeSummary:
    """What :func:`degrade_sequence` wrote."""

    path: Path
    frames: int
    width: int
    height: int
    camera: CameraModelConfig
    seconds: float

    def __str__(self) -> str:
        return (
            f"{self.path}: {self.frames} frames {self.width}x{self.height}, camera "
            f"'{self.camera.name}', salt-and-pepper {100 * self.camera.salt_pepper:.2f} %, "
            f"in {self.seconds:.2f} s ({self.frames / max(self.seconds, 1e-9):.1f} frames/s)"
        )


def _output_calibration(plan: CropResize, calibration: CameraCalibration) -> CameraCalibration:
    camera = plan.camera(calibration.camera)
    output = calibration.output
    if output == "none":
        return CameraCalibration(camera, "none", plan.width, plan.height)
    sx = plan.width / calibration.camera.width
    sy = plan.height / calibration.camera.height
    out_w = max(1, round(calibration.output_width * sx))
    out_h = max(1, round(calibration.output_height * sy))
    if isinstance(output, Camera):
        output = output.scaled(out_w / output.width, out_h / output.height, out_w, out_h)
    return CameraCalibration(camera, output, out_w, out_h)


class _MotionSource:
    """Image velocities of a rendered sequence, from its depth maps and ground-truth poses."""

    def __init__(self, seq: Sequence) -> None:
        gt = seq.groundtruth
        if gt is None:
            raise ValueError(f"{seq.root}: motion blur needs ground-truth poses (groundtruth.txt)")
        stamps = seq.timestamps_secs
        index = np.searchsorted(gt.timestamps_secs, stamps).clip(0, len(gt) - 1)
        before = (index - 1).clip(0, len(gt) - 1)
        nearest = np.where(
            np.abs(gt.timestamps_secs[before] - stamps)
            < np.abs(gt.timestamps_secs[index] - stamps),
            before,
            index,
        )
        if np.any(np.abs(gt.timestamps_secs[nearest] - stamps) > 1e-6):
            raise ValueError(f"{seq.root}: motion blur needs a ground-truth pose for every frame")
        poses = np.tile(np.eye(4), (len(gt), 1, 1))
        poses[:, :3, :3] = gt.rotations()
        poses[:, :3, 3] = gt.positions
        self.poses = poses[nearest]
        self.seq = seq
        self.rays = camera_rays(seq.calibration.camera)

    def velocity(self, i: int) -> NDArray[np.float32]:
        depth = self.seq.depth(i)
        if depth is None:
            raise ValueError(
                f"{self.seq.root}: motion blur needs depth maps (render with srvo synth)"
            )
        n = len(self.seq)
        a, b = max(i - 1, 0), min(i + 1, n - 1)
        if a == b:
            return np.zeros((*depth.shape, 2), np.float32)
        stamps = self.seq.timestamps_secs
        return image_velocity(
            self.seq.calibration.camera,
            depth,
            self.poses[i],
            self.poses[a],
            self.poses[b],
            float(stamps[b] - stamps[a]),
            rays=self.rays,
        )


class FrameDegrader:
    """The degradation of one sequence, frame by frame (what :func:`degrade_sequence` writes,
    and what ``srvo run --degrade`` and the experiments apply on the fly without writing).

    Args:
        seq: The open source sequence.
        config: The degradation.

    Attributes:
        calibration: Camera and rectification of the degraded frames.
        photometric: Their photometric calibration: the camera model's true vignette and
            response, else the source's resampled to the sensor size, else ``None``.
        model: The configured camera model.

    Raises:
        ValueError: Invalid settings, or a motion stage without depth and poses.
    """

    def __init__(self, seq: Sequence, config: DegradeConfig) -> None:
        camera_config = config.camera_model_config()
        check_image_size(config.width, config.height, "degrade size")
        self.seq = seq
        self.config = config
        cam = seq.calibration.camera
        self.plan = plan_resize(cam.width, cam.height, config.width, config.height, config.aspect)
        self._exposures = seq.exposures_ms
        base_exposure = float(np.median(self._exposures)) if self._exposures is not None else 10.0
        self.model = CameraModel(
            camera_config,
            self.plan,
            seed=config.seed,
            base_exposure_ms=base_exposure,
            antialias=config.antialias,
        )
        self._motion = _MotionSource(seq) if self.model.needs_motion else None
        photometric = self.model.photometric()
        if photometric is None and seq.photometric.vignette is not None:
            # No lens model of our own: the source's calibration, resampled, still describes it.
            vignette = np.clip(self.plan.apply(seq.photometric.vignette), 1e-6, None)
            photometric = PhotometricCalibration(
                seq.photometric.inverse_response, (vignette / vignette.max()).astype(np.float32)
            )
        elif photometric is None and seq.photometric.inverse_response is not None:
            photometric = PhotometricCalibration(seq.photometric.inverse_response, None)
        self.photometric: PhotometricCalibration | None = photometric
        self.calibration = _output_calibration(self.plan, seq.calibration)

    @property
    def reports_exposure(self) -> bool:
        """Whether the degraded sequence reports exposures (``times.txt``)."""
        return self.model.config.report_exposure

    def apply(self, i: int) -> tuple[NDArray[np.uint8], float]:
        """Frame ``i`` degraded, and its exposure in milliseconds (the source's own exposure
        when the camera model does not change it)."""
        t = float(self.seq.timestamps_secs[i])
        velocity = self._motion.velocity(i) if self._motion is not None else None
        image, exposure_ms = self.model.apply(self.seq.frame(i), FrameContext(i, t, velocity))
        config = self.model.config
        if (
            self._exposures is not None
            and not config.exposure_drift_stops
            and not config.gain_jitter
        ):
            exposure_ms = float(self._exposures[i])  # the source's own exposure carries over
        return image, exposure_ms


def degrade_sequence(
    source: str | Path | Sequence,
    out: str | Path,
    config: DegradeConfig,
    *,
    overwrite: bool = False,
) -> DegradeSummary:
    """Writes the degraded copy of sequence ``source`` (a TUM monoVO folder, or an open
    sequence of any layout from :func:`srvo.data.open_sequence`) to ``out``.

    The folder appears complete or not at all (see :mod:`srvo.outputs`); frame names and ids
    are the source's.

    Raises:
        FileNotFoundError / SequenceFormatError: ``source`` is missing or malformed.
        OutputExistsError: ``out`` exists and ``overwrite`` is false.
        UnsafeOutputError: ``out`` is, contains or is inside ``source``, or is not srvo's.
        ValueError: Invalid settings, or a motion stage without depth and poses.
    """
    start = time.perf_counter()
    camera_config = config.camera_model_config()
    check_image_size(config.width, config.height, "degrade size")
    source_root = source.root if isinstance(source, Sequence) else Path(source)
    check_output(out, inputs=[source_root], overwrite=overwrite)  # before reading anything
    seq = source if isinstance(source, Sequence) else Sequence(source)
    degrader = FrameDegrader(seq, config)
    plan = degrader.plan
    with SequenceWriter(
        out,
        degrader.calibration,
        photometric=degrader.photometric,
        overwrite=overwrite,
        inputs=[seq.root],
    ) as writer:
        for i in range(len(seq)):
            image, exposure_ms = degrader.apply(i)
            writer.add(
                image,
                float(seq.timestamps_secs[i]),
                exposure_ms=exposure_ms if camera_config.report_exposure else None,
                frame_id=int(seq.times.ids[i]),
                name=source_frame_name(seq, i),
            )
        copy_groundtruth(seq, writer.staging)
        record = {
            "source": str(seq.root),
            **{k: v for k, v in asdict(config).items() if k != "camera"},
            "camera": asdict(camera_config),
            "crop": asdict(plan),
        }
        writer.path("degrade.json").write_text(json.dumps(record, indent=2) + "\n")
    seq.close()
    return DegradeSummary(
        Path(out), len(seq), config.width, config.height, camera_config, time.perf_counter() - start
    )
