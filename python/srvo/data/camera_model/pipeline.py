"""The camera model applied to one frame, stage by stage in physical order."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Camera
from srvo.data.camera_model.motion import blur_and_shutter
from srvo.data.camera_model.presets import CameraModelConfig
from srvo.data.camera_model.sensor import (
    exposure_gain,
    inverse_response,
    jpeg_round_trip,
    quantize,
    salt_and_pepper,
    sensor_noise,
    vignette_factor,
)
from srvo.data.photometric import PhotometricCalibration
from srvo.data.resize import bicubic_resize

__all__ = ["CameraModel", "CropResize", "FrameContext"]

# Independent random streams per stage: default_rng([seed, frame, stage]).
_STREAM_GAIN, _STREAM_NOISE, _STREAM_IMPULSE = 1, 2, 3


@dataclass(frozen=True)
class CropResize:
    """A centre crop followed by a resize (see :func:`srvo.data.degrade.plan_resize`).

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

    def apply(
        self, image: NDArray[np.generic], *, antialias: bool = True, kernel: str = "bicubic"
    ) -> NDArray[np.float32]:
        """Crops and resamples one image (float32 out)."""
        cropped = image[
            self.top : self.top + self.crop_height, self.left : self.left + self.crop_width
        ]
        if kernel == "area":
            src = np.ascontiguousarray(cropped, dtype=np.float32)
            return np.asarray(
                cv2.resize(src, (self.width, self.height), interpolation=cv2.INTER_AREA), np.float32
            )
        return bicubic_resize(cropped, self.width, self.height, antialias=antialias)

    def camera(self, camera: Camera) -> Camera:
        """The camera of the output images (pixel-centre rule, exact)."""
        cropped = camera.cropped(self.left, self.top, self.crop_width, self.crop_height)
        return cropped.scaled(self.scale_x, self.scale_y, self.width, self.height)


@dataclass(frozen=True)
class FrameContext:
    """What the camera model needs to know about one source frame.

    Attributes:
        index: Frame index (seeds the random stages).
        timestamp_secs: Frame time (drives the exposure drift).
        velocity: Image velocity ``(H, W, 2)`` in px/s at the source size, when blur or rolling
            shutter is on.
    """

    index: int
    timestamp_secs: float
    velocity: NDArray[np.float32] | None = None


class CameraModel:
    """A configured camera: maps clean source frames to what the low-cost sensor records.

    Args:
        config: The stage parameters.
        plan: Crop and resize from the source size to the sensor size.
        seed: Seeds every random stage (per frame and stage, so frames are independent of order).
        base_exposure_ms: Exposure reported at gain 1.
        antialias: Antialias the bicubic kernel when shrinking.
    """

    def __init__(
        self,
        config: CameraModelConfig,
        plan: CropResize,
        *,
        seed: int,
        base_exposure_ms: float = 10.0,
        antialias: bool = True,
    ) -> None:
        config.validate()
        self.config = config
        self.plan = plan
        self.seed = seed
        self.base_exposure_ms = base_exposure_ms
        self.antialias = antialias
        self._phase = float(np.random.default_rng([seed, 0, 0]).uniform(0, 2 * math.pi))
        self._source_vignette: NDArray[np.float32] | None = None

    @property
    def needs_motion(self) -> bool:
        """Whether frames need an image velocity field."""
        return self.config.exposure_ms > 0 or self.config.readout_ms > 0

    def sensor_vignette(self) -> NDArray[np.float32] | None:
        """The true vignette at the sensor size (what ``vignette.png`` records), if any."""
        if self.config.vignette <= 0:
            return None
        return vignette_factor(self.plan.width, self.plan.height, self.config.vignette)

    def photometric(self) -> PhotometricCalibration | None:
        """The true response and vignette, for ``pcalib.txt`` / ``vignette.png``."""
        vignette = self.sensor_vignette()
        response = (
            inverse_response(self.config.response_gamma)
            if self.config.response_gamma != 1.0
            else None
        )
        if vignette is None and response is None:
            return None
        if response is None:
            response = inverse_response(1.0)
        return PhotometricCalibration(response, vignette)

    def gain(self, ctx: FrameContext) -> float:
        """Exposure relative to the reference for frame ``ctx``."""
        c = self.config
        rng = np.random.default_rng([self.seed, ctx.index, _STREAM_GAIN])
        return exposure_gain(
            ctx.timestamp_secs,
            drift_stops=c.exposure_drift_stops,
            period_secs=c.exposure_period_secs,
            phase=self._phase,
            jitter=c.gain_jitter,
            rng=rng,
        )

    def apply(
        self, source: NDArray[np.uint8], ctx: FrameContext
    ) -> tuple[NDArray[np.uint8], float]:
        """Runs every stage on one clean source frame.

        Returns:
            The recorded 8-bit frame at the sensor size and its true exposure in milliseconds.

        Raises:
            ValueError: Blur or rolling shutter is on and ``ctx.velocity`` is missing.
        """
        c = self.config
        irradiance = source.astype(np.float32)
        if self.needs_motion:  # 1. motion blur and rolling shutter
            if ctx.velocity is None:
                raise ValueError(
                    "motion blur / rolling shutter need the image velocity (depth + poses)"
                )
            irradiance = blur_and_shutter(
                irradiance,
                ctx.velocity,
                exposure_secs=c.exposure_ms / 1e3,
                readout_secs=c.readout_ms / 1e3,
            )
        if c.vignette > 0:  # 2. vignetting, a property of the lens: independent of resolution
            if self._source_vignette is None or self._source_vignette.shape != irradiance.shape:
                self._source_vignette = vignette_factor(
                    irradiance.shape[1], irradiance.shape[0], c.vignette
                )
            irradiance = irradiance * self._source_vignette
        gain = self.gain(ctx)  # 3. exposure
        irradiance = irradiance * np.float32(gain)
        irradiance = self.plan.apply(
            irradiance, antialias=self.antialias, kernel=c.resize_kernel
        )  # 4.
        if c.full_well_electrons > 0 or c.read_noise_dn > 0:  # 5. sensor noise, response, 8 bits
            rng = np.random.default_rng([self.seed, ctx.index, _STREAM_NOISE])
            irradiance = sensor_noise(
                irradiance,
                full_well_electrons=c.full_well_electrons,
                read_noise_dn=c.read_noise_dn,
                rng=rng,
            )
        image = quantize(irradiance, c.response_gamma)
        if c.jpeg_quality > 0:  # 6. compression
            image = jpeg_round_trip(image, c.jpeg_quality)
        if c.salt_pepper > 0:  # 7. impulses, after JPEG so they are exactly 0 / 255
            image, _ = salt_and_pepper(
                image, c.salt_pepper, np.random.default_rng([self.seed, ctx.index, _STREAM_IMPULSE])
            )
        return image, self.base_exposure_ms * gain
