"""The photometric and sensor stages of the camera model, each a pure function of its inputs.

Values are irradiance in 8-bit grey levels at the reference exposure (float32) until
:func:`quantize`; random stages take their own ``numpy.random.Generator``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "exposure_gain",
    "inverse_response",
    "jpeg_round_trip",
    "quantize",
    "salt_and_pepper",
    "sensor_noise",
    "vignette_factor",
]


_POISSON_EXACT_BELOW = 50.0  # electrons


def vignette_factor(width: int, height: int, strength: float) -> NDArray[np.float32]:
    """``1 − v·r²`` at pixel centres, ``r`` the distance from the centre over the half-diagonal."""
    half_diagonal = 0.5 * math.hypot(width, height)
    u = (np.arange(width, dtype=np.float64) - (width - 1) / 2) / half_diagonal
    v = (np.arange(height, dtype=np.float64) - (height - 1) / 2) / half_diagonal
    return (1.0 - strength * (u[None, :] ** 2 + v[:, None] ** 2)).astype(np.float32)


def exposure_gain(
    t_secs: float,
    *,
    drift_stops: float,
    period_secs: float,
    phase: float,
    jitter: float,
    rng: np.random.Generator,
) -> float:
    """Exposure relative to the reference: a smooth drift ``2^(A sin(2πt/T + φ))`` times a
    per-frame gain ``exp(N(0, jitter))`` (log-normal, median 1)."""
    drift = 2.0 ** (drift_stops * math.sin(2 * math.pi * t_secs / period_secs + phase))
    return float(drift * math.exp(rng.normal(0.0, jitter))) if jitter > 0 else float(drift)


def sensor_noise(
    irradiance: NDArray[np.float32],
    *,
    full_well_electrons: float,
    read_noise_dn: float,
    rng: np.random.Generator,
) -> NDArray[np.float32]:
    """Poisson shot noise (``full_well`` electrons at 255) plus Gaussian read noise, clipped to
    ``[0, 255]``. Variance at level ``μ``: ``μ·255/full_well + σ_read²``."""
    out = np.clip(irradiance, 0.0, 255.0).astype(np.float64)
    if full_well_electrons > 0:
        per_dn = full_well_electrons / 255.0
        electrons = out * per_dn
        # Poisson draws are slow; above 50 electrons N(λ, λ) has the same mean and variance and a
        # negligible difference in shape, so only dark pixels take the exact draw.
        noisy = electrons + np.sqrt(electrons) * rng.standard_normal(electrons.shape)
        dark = electrons < _POISSON_EXACT_BELOW
        noisy[dark] = rng.poisson(electrons[dark])
        out = noisy / per_dn
    if read_noise_dn > 0:
        out = out + rng.normal(0.0, read_noise_dn, size=out.shape)
    return np.clip(out, 0.0, 255.0).astype(np.float32)


def inverse_response(gamma: float) -> NDArray[np.float32]:
    """``pcalib.txt`` values for the response ``255·(E/255)^(1/γ)``: ``G⁻¹[k] = 255·(k/255)^γ``."""
    return (255.0 * (np.arange(256, dtype=np.float64) / 255.0) ** gamma).astype(np.float32)


def quantize(irradiance: NDArray[np.float32], gamma: float) -> NDArray[np.uint8]:
    """Applies the response ``255·(E/255)^(1/γ)`` and rounds to 8 bits."""
    x = np.clip(irradiance, 0.0, 255.0)
    if gamma != 1.0:
        # float32 throughout (NEP 50 keeps Python scalars from widening it); the cast only
        # tells the type checker so.
        x = (255.0 * (x / 255.0) ** (1.0 / gamma)).astype(np.float32)
    out: NDArray[np.uint8] = np.rint(x).astype(np.uint8)
    return out


def jpeg_round_trip(image: NDArray[np.uint8], quality: int) -> NDArray[np.uint8]:
    """Encodes as baseline JPEG at ``quality`` (OpenCV/libjpeg) and decodes it again."""
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError(f"JPEG encoding failed for a {image.shape} image")
    decoded = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    return np.ascontiguousarray(decoded, dtype=np.uint8)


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
