"""Classical upsamplers and the switching-median impulse filter (numpy + OpenCV, no torch).

- :func:`bicubic_upsample` is *the* bicubic of the SR module: the data layer's
  :func:`srvo.data.resize.bicubic_resize`, which is OpenCV ``INTER_CUBIC`` (Keys, a = −0.75)
  when enlarging and equals ``F.interpolate(mode="bicubic", align_corners=False)`` and ONNX
  ``Resize(cubic, cubic_coeff_a=−0.75, half_pixel)``. Training and inference both call it.
- :func:`switching_median` replaces only the detected impulses (pixels at exactly 0 or 255)
  by the 3×3 median (``cv2.medianBlur``, replicated borders); every other pixel is untouched.
- :func:`classical_sr` chains the two: noisy bicubic (the paper's baseline), or switching
  median followed by bicubic or Lanczos (OpenCV ``INTER_LANCZOS4``, 8×8 taps).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from srvo.data.resize import bicubic_resize

__all__ = [
    "CLASSICAL_METHODS",
    "bicubic_upsample",
    "classical_sr",
    "impulse_mask",
    "lanczos_upsample",
    "switching_median",
    "to_uint8",
    "to_unit_float",
]

CLASSICAL_METHODS = ("bicubic", "median_bicubic", "median_lanczos")
"""Names :func:`classical_sr` accepts."""


def _check_image(image: NDArray[np.generic]) -> None:
    if image.ndim != 2:
        raise ValueError(f"expected a 2-D (H, W) grayscale image, got shape {image.shape}")
    if image.dtype not in (np.uint8, np.float32, np.float64):
        raise ValueError(f"expected a uint8 or float image, got {image.dtype}")


def to_unit_float(image: NDArray[np.generic]) -> NDArray[np.float32]:
    """uint8 ``[0, 255]`` → float32 ``[0, 1]``; float input is taken to be on ``[0, 1]``."""
    _check_image(image)
    if image.dtype == np.uint8:
        return image.astype(np.float32) / np.float32(255.0)
    return np.ascontiguousarray(image, dtype=np.float32)


def to_uint8(image: NDArray[np.floating]) -> NDArray[np.uint8]:
    """float ``[0, 1]`` → uint8 by ``clip(rint(255·x))`` (the SR metrics' convention)."""
    return np.clip(np.rint(np.asarray(image, np.float64) * 255.0), 0, 255).astype(np.uint8)


def bicubic_upsample(image: NDArray[np.generic], width: int, height: int) -> NDArray[np.float32]:
    """Bicubic to ``width × height`` as float32 on ``[0, 1]`` (no clipping).

    Args:
        image: ``(h, w)`` uint8, or float on ``[0, 1]``.
        width: Output width.
        height: Output height.
    """
    return bicubic_resize(to_unit_float(image), width, height)


def lanczos_upsample(image: NDArray[np.generic], width: int, height: int) -> NDArray[np.float32]:
    """OpenCV Lanczos-4 to ``width × height`` as float32 on ``[0, 1]`` (no clipping)."""
    src = to_unit_float(image)
    return np.asarray(cv2.resize(src, (width, height), interpolation=cv2.INTER_LANCZOS4))


def impulse_mask(image: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Pixels at exactly 0 or 255 (the salt-and-pepper candidates)."""
    mask: NDArray[np.bool_] = (image == 0) | (image == 255)
    return mask


def switching_median(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Replaces only the 0/255 pixels by their 3×3 median (replicated borders).

    Raises:
        ValueError: Not a 2-D uint8 image.
    """
    _check_image(image)
    if image.dtype != np.uint8:
        raise ValueError(f"the switching median needs a uint8 image, got {image.dtype}")
    median = np.asarray(cv2.medianBlur(np.ascontiguousarray(image), 3), dtype=np.uint8)
    return np.where(impulse_mask(image), median, image)


def classical_sr(
    image: NDArray[np.uint8], width: int, height: int, method: str = "bicubic"
) -> NDArray[np.float32]:
    """A classical method by name (see :data:`CLASSICAL_METHODS`), float32 on ``[0, 1]`` out.

    Raises:
        ValueError: Unknown method or bad image.
    """
    if method not in CLASSICAL_METHODS:
        raise ValueError(
            f"unknown classical method {method!r}; expected one of {CLASSICAL_METHODS}"
        )
    if method == "bicubic":
        return bicubic_upsample(image, width, height)
    clean = switching_median(image)
    if method == "median_bicubic":
        return bicubic_upsample(clean, width, height)
    return lanczos_upsample(clean, width, height)
