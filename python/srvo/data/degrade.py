"""``srvo degrade``: the reference paper's degradation of a sequence.

Each raw frame is resampled to the target size (see :mod:`srvo.data.resize` for the kernel),
rounded to 8 bits, and salt-and-pepper noise replaces an exact fraction of its pixels (half with
0, half with 255). Intrinsics follow the pixel-centre rule ``cx' = (cx + 0.5)·s − 0.5``; times,
exposures, ground truth and the photometric calibration (vignette resampled) carry over.

Aspect ratio: with ``aspect="crop"`` (default) the frame is first centre-cropped to the target
aspect ratio, so pixels stay square (1280×1024 → crop 1280×960 → ×0.55 → 704×528);
``aspect="stretch"`` scales the axes independently.

Noise is drawn per frame from ``default_rng([seed, frame_index])``: the same seed gives the same
bytes whatever order or subset of frames is processed.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration
from srvo.data.photometric import PhotometricCalibration
from srvo.data.resize import bicubic_resize
from srvo.data.sequence import Sequence, SequenceWriter

__all__ = [
    "ASPECT_RULES",
    "CropResize",
    "DegradeConfig",
    "DegradeSummary",
    "degrade_sequence",
    "plan_resize",
    "salt_and_pepper",
]

ASPECT_RULES = ("crop", "stretch")


@dataclass(frozen=True)
class CropResize:
    """A centre crop followed by a resize.

    Attributes:
        left: Columns removed on the left.
        top: Rows removed at the top.
        crop_width: Width after cropping.
        crop_height: Height after cropping.
        width: Final width.
        height: Final height.
    """

    left: int
    top: int
    crop_width: int
    crop_height: int
    width: int
    height: int

    @property
    def scale_x(self) -> float:
        """Horizontal scale of the resize."""
        return self.width / self.crop_width

    @property
    def scale_y(self) -> float:
        """Vertical scale of the resize."""
        return self.height / self.crop_height

    def apply(self, image: NDArray[np.generic], *, antialias: bool = True) -> NDArray[np.float32]:
        """Crops and resamples one image (float32 out)."""
        cropped = image[
            self.top : self.top + self.crop_height, self.left : self.left + self.crop_width
        ]
        return bicubic_resize(cropped, self.width, self.height, antialias=antialias)

    def camera(self, camera: Camera) -> Camera:
        """The camera of the output images."""
        cropped = camera.cropped(self.left, self.top, self.crop_width, self.crop_height)
        return cropped.scaled(self.scale_x, self.scale_y, self.width, self.height)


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


def salt_and_pepper(
    image: NDArray[np.uint8], fraction: float, rng: np.random.Generator
) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    """Sets exactly ``round(fraction·H·W)`` distinct pixels, half to 0 and the rest to 255.

    Returns:
        The noisy copy and the mask of the replaced pixels.

    Raises:
        ValueError: ``fraction`` outside ``[0, 1]`` or a non-uint8 image.
    """
    if image.dtype != np.uint8:
        raise ValueError(f"expected a uint8 image, got {image.dtype}")
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"noise fraction must be in [0, 1], got {fraction}")
    count = round(fraction * image.size)
    chosen = rng.choice(image.size, size=count, replace=False)
    noisy = image.copy()
    flat = noisy.reshape(-1)
    flat[chosen[: count // 2]] = 0
    flat[chosen[count // 2 :]] = 255
    mask = np.zeros(image.size, dtype=bool)
    mask[chosen] = True
    return noisy, mask.reshape(image.shape)


@dataclass(frozen=True)
class DegradeConfig:
    """The degradation.

    Attributes:
        width: Output width.
        height: Output height.
        noise: Salt-and-pepper fraction (the paper uses 0.004).
        seed: Seeds the noise.
        aspect: ``"crop"`` or ``"stretch"``.
        antialias: Antialias when downscaling.
    """

    width: int
    height: int
    noise: float = 0.004
    seed: int = 0
    aspect: str = "crop"
    antialias: bool = True


@dataclass(frozen=True)
class DegradeSummary:
    """What :func:`degrade_sequence` wrote."""

    path: Path
    frames: int
    width: int
    height: int
    noise: float
    seconds: float

    def __str__(self) -> str:
        return (
            f"{self.path}: {self.frames} frames {self.width}x{self.height}, "
            f"salt-and-pepper {100 * self.noise:.2f} %, in {self.seconds:.2f} s "
            f"({self.frames / max(self.seconds, 1e-9):.1f} frames/s)"
        )


def degrade_frame(
    plan: CropResize, raw: NDArray[np.uint8], config: DegradeConfig, index: int
) -> NDArray[np.uint8]:
    """Degrades one raw frame (resize, round to 8 bits, salt and pepper)."""
    resized = plan.apply(raw, antialias=config.antialias)
    image = np.clip(np.rint(resized), 0, 255).astype(np.uint8)
    if config.noise > 0:
        image, _ = salt_and_pepper(image, config.noise, np.random.default_rng([config.seed, index]))
    return image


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


def degrade_sequence(
    source: str | Path, out: str | Path, config: DegradeConfig, *, overwrite: bool = False
) -> DegradeSummary:
    """Writes the degraded copy of sequence ``source`` to ``out``.

    Raises:
        FileNotFoundError / SequenceFormatError: ``source`` is missing or malformed.
        FileExistsError: ``out`` exists and ``overwrite`` is false.
        ValueError: Invalid settings.
    """
    start = time.perf_counter()
    if not 0.0 <= config.noise <= 1.0:
        raise ValueError(f"noise fraction must be in [0, 1], got {config.noise}")
    seq = Sequence(source)
    cam = seq.calibration.camera
    plan = plan_resize(cam.width, cam.height, config.width, config.height, config.aspect)
    vignette = seq.photometric.vignette
    if vignette is not None:
        vignette = np.clip(plan.apply(vignette), 1e-6, None)
        vignette = (vignette / vignette.max()).astype(np.float32)
    photometric = PhotometricCalibration(seq.photometric.inverse_response, vignette)
    exposures = seq.exposures_ms
    with SequenceWriter(
        out,
        _output_calibration(plan, seq.calibration),
        photometric=photometric,
        overwrite=overwrite,
    ) as writer:
        for i in range(len(seq)):
            writer.add(
                degrade_frame(plan, seq.frame(i), config, i),
                float(seq.timestamps_secs[i]),
                exposure_ms=None if exposures is None else float(exposures[i]),
            )
    for name in ("groundtruth.txt", "groundtruthSync.txt"):
        if (seq.root / name).exists():
            shutil.copyfile(seq.root / name, Path(out) / name)
    record = {"source": str(seq.root), **asdict(config), "crop": asdict(plan)}
    (Path(out) / "degrade.json").write_text(json.dumps(record, indent=2) + "\n")
    seq.close()
    return DegradeSummary(
        Path(out), len(seq), config.width, config.height, config.noise, time.perf_counter() - start
    )
