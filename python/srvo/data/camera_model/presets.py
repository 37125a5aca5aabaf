"""Named settings of the camera model.

``clean`` only resizes; ``paper`` is the reference paper's degradation (antialiased bicubic and
0.4 % salt and pepper); ``vignette`` adds 20 % uncalibrated vignetting to it; ``mild``,
``moderate`` and ``severe`` add, increasingly, motion blur, rolling shutter, vignetting, exposure
drift, sensor noise, a gamma response and JPEG, always with the paper's salt and pepper.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["PRESETS", "RESIZE_KERNELS", "CameraModelConfig", "preset"]

RESIZE_KERNELS = ("bicubic", "area")
"""``bicubic``: antialiased bicubic (the paper's); ``area``: box integration per sensor pixel."""


@dataclass(frozen=True)
class CameraModelConfig:
    """Every parameter of the camera model (0 switches a stage off).

    Attributes:
        name: Preset name (or ``"custom"``).
        resize_kernel: How the image reaches the sensor size (see :data:`RESIZE_KERNELS`).
        exposure_ms: Integration time for motion blur.
        readout_ms: Rolling-shutter readout time, top row to bottom row.
        vignette: ``v`` of the fall-off ``1 − v·r²`` (r over the half-diagonal).
        exposure_drift_stops: Amplitude of a smooth auto-exposure drift, in stops.
        exposure_period_secs: Period of the drift.
        gain_jitter: Relative standard deviation of an independent per-frame gain.
        report_exposure: Write the true exposure to ``times.txt`` (else none, as cheap cameras).
        full_well_electrons: Electrons at full scale; sets Poisson shot noise (0: none).
        read_noise_dn: Standard deviation of Gaussian read noise, in 8-bit grey levels.
        response_gamma: Output is ``255·(E/255)^(1/γ)``; 1 is linear.
        jpeg_quality: JPEG quality 1–100 (0: no compression).
        salt_pepper: Fraction of pixels replaced by 0 or 255 after everything else.
    """

    name: str = "custom"
    resize_kernel: str = "bicubic"
    exposure_ms: float = 0.0
    readout_ms: float = 0.0
    vignette: float = 0.0
    exposure_drift_stops: float = 0.0
    exposure_period_secs: float = 8.0
    gain_jitter: float = 0.0
    report_exposure: bool = True
    full_well_electrons: float = 0.0
    read_noise_dn: float = 0.0
    response_gamma: float = 1.0
    jpeg_quality: int = 0
    salt_pepper: float = 0.0

    def validate(self) -> None:
        """Raises ``ValueError`` naming the first out-of-range parameter."""
        if self.resize_kernel not in RESIZE_KERNELS:
            raise ValueError(
                f"resize_kernel must be one of {RESIZE_KERNELS}, got {self.resize_kernel!r}"
            )
        for name in (
            "exposure_ms",
            "readout_ms",
            "exposure_drift_stops",
            "gain_jitter",
            "full_well_electrons",
            "read_noise_dn",
        ):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.vignette < 1:
            raise ValueError(f"vignette must be in [0, 1), got {self.vignette}")
        if not self.exposure_period_secs > 0 or not self.response_gamma > 0:
            raise ValueError("exposure_period_secs and response_gamma must be positive")
        if not (self.jpeg_quality == 0 or 1 <= self.jpeg_quality <= 100):
            raise ValueError(f"jpeg_quality must be 0 (off) or 1..100, got {self.jpeg_quality}")
        if not 0 <= self.salt_pepper <= 1:
            raise ValueError(f"salt_pepper must be in [0, 1], got {self.salt_pepper}")

    def replace(self, **changes: object) -> CameraModelConfig:
        """A copy with some parameters changed (validated)."""
        updated = dataclasses.replace(self, **changes)  # type: ignore[arg-type]
        updated.validate()
        return updated


_PAPER_SP = 0.004

PRESETS: dict[str, CameraModelConfig] = {
    "clean": CameraModelConfig("clean"),
    "paper": CameraModelConfig("paper", salt_pepper=_PAPER_SP),
    "vignette": CameraModelConfig("vignette", vignette=0.2, salt_pepper=_PAPER_SP),
    "mild": CameraModelConfig(
        "mild",
        resize_kernel="area",
        exposure_ms=6.0,
        readout_ms=12.0,
        vignette=0.2,
        exposure_drift_stops=0.25,
        gain_jitter=0.01,
        full_well_electrons=10000.0,
        read_noise_dn=0.8,
        response_gamma=1.8,
        jpeg_quality=92,
        salt_pepper=_PAPER_SP,
    ),
    "moderate": CameraModelConfig(
        "moderate",
        resize_kernel="area",
        exposure_ms=14.0,
        readout_ms=22.0,
        vignette=0.35,
        exposure_drift_stops=0.5,
        gain_jitter=0.03,
        full_well_electrons=4000.0,
        read_noise_dn=1.5,
        response_gamma=2.2,
        jpeg_quality=80,
        salt_pepper=_PAPER_SP,
    ),
    "severe": CameraModelConfig(
        "severe",
        resize_kernel="area",
        exposure_ms=28.0,
        readout_ms=30.0,
        vignette=0.5,
        exposure_drift_stops=1.0,
        gain_jitter=0.06,
        full_well_electrons=1500.0,
        read_noise_dn=3.0,
        response_gamma=2.2,
        jpeg_quality=60,
        report_exposure=False,
        salt_pepper=_PAPER_SP,
    ),
}
"""The named presets."""


def preset(name: str) -> CameraModelConfig:
    """The preset ``name``.

    Raises:
        ValueError: Unknown name.
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(
            f"unknown camera preset {name!r}: expected one of {', '.join(PRESETS)}"
        ) from None
