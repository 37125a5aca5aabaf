"""PSNR and SSIM in the SR-paper convention (numpy + OpenCV, no torch).

Both take two grayscale uint8 images of the same shape: the SR output is first clipped and
rounded to uint8 (:func:`srvo.sr.baselines.to_uint8`, as BasicSR ``tensor2img`` and EDSR
``quantize``), and the maths runs in float64 on ``[0, 255]`` (L = 255).

- PSNR = ``10·log10(255² / MSE)``.
- SSIM = Wang et al. 2004 (``ssim_index.m``): an 11×11 Gaussian window with σ = 1.5, C1 =
  (0.01·L)², C2 = (0.03·L)², population (co)variances, the mean of the *valid* SSIM map (5
  pixels lost per side, as MATLAB ``filter2(..., 'valid')``). This equals
  ``skimage.metrics.structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
  use_sample_covariance=False, data_range=255)`` and BasicSR ``calculate_ssim`` (not the
  auto-downsampling 2009 ``ssim.m``, which moves SSIM by up to 0.12 at this size).
- ``shave`` crops that many pixels from every side first (BasicSR ``crop_border``). The
  experiments use ``shave = ceil(scale)``: 3 at 320×240 → 704×528 and 4 at 192×144 → 704×528
  (:func:`default_shave`).
"""

from __future__ import annotations

import math
from fractions import Fraction

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["default_shave", "psnr", "ssim"]

_L = 255.0
_C1 = (0.01 * _L) ** 2
_C2 = (0.03 * _L) ** 2
_WIN = 11
_SIGMA = 1.5


def default_shave(scale: Fraction | float) -> int:
    """``ceil(scale)`` pixels per side (3 for 11/5, 4 for 11/3)."""
    return math.ceil(scale)


def _prepare(
    a: NDArray[np.uint8], b: NDArray[np.uint8], shave: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    for name, img in (("sr", a), ("hr", b)):
        if img.dtype != np.uint8:
            raise ValueError(
                f"{name}: expected a uint8 image (clip and round first), got {img.dtype}"
            )
        if img.ndim != 2:
            raise ValueError(f"{name}: expected a 2-D (H, W) image, got shape {img.shape}")
    if a.shape != b.shape:
        raise ValueError(f"shapes differ: {a.shape} vs {b.shape}")
    if shave < 0 or 2 * shave >= min(a.shape):
        raise ValueError(f"shave {shave} does not fit an image of shape {a.shape}")
    if shave:
        a, b = a[shave:-shave, shave:-shave], b[shave:-shave, shave:-shave]
    return a.astype(np.float64), b.astype(np.float64)


def psnr(sr: NDArray[np.uint8], hr: NDArray[np.uint8], *, shave: int = 0) -> float:
    """Peak signal-to-noise ratio in dB (``inf`` for identical images).

    Args:
        sr: Super-resolved image, uint8.
        hr: Ground truth, uint8, same shape.
        shave: Pixels cropped from every side first.

    Raises:
        ValueError: Wrong dtype, rank or shapes.
    """
    a, b = _prepare(sr, hr, shave)
    mse = float(np.mean((a - b) ** 2))
    return math.inf if mse == 0 else 10.0 * math.log10(_L * _L / mse)


def ssim(sr: NDArray[np.uint8], hr: NDArray[np.uint8], *, shave: int = 0) -> float:
    """Structural similarity, Wang et al. 2004 (see the module docstring).

    Args:
        sr: Super-resolved image, uint8.
        hr: Ground truth, uint8, same shape.
        shave: Pixels cropped from every side first.

    Raises:
        ValueError: Wrong dtype, rank or shapes, or an image smaller than the 11×11 window.
    """
    a, b = _prepare(sr, hr, shave)
    if min(a.shape) < _WIN:
        raise ValueError(f"SSIM needs at least {_WIN}×{_WIN} pixels, got {a.shape}")
    g = cv2.getGaussianKernel(_WIN, _SIGMA, ktype=cv2.CV_64F)

    def blur(x: NDArray[np.float64]) -> NDArray[np.float64]:
        out = cv2.sepFilter2D(x, cv2.CV_64F, g, g, borderType=cv2.BORDER_REFLECT)
        r = _WIN // 2
        return np.asarray(out, np.float64)[r:-r, r:-r]

    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a**2
    var_b = blur(b * b) - mu_b**2
    cov = blur(a * b) - mu_a * mu_b
    num = (2 * mu_a * mu_b + _C1) * (2 * cov + _C2)
    den = (mu_a**2 + mu_b**2 + _C1) * (var_a + var_b + _C2)
    return float(np.mean(num / den))
