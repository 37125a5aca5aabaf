"""Bicubic resampling, with the kernel and antialiasing stated.

- Upscaling uses OpenCV ``INTER_CUBIC``: Keys' cubic with ``a = −0.75`` at the source sampling
  rate (no antialiasing is needed when enlarging). This equals PyTorch's
  ``F.interpolate(mode="bicubic", align_corners=False)``, so SR training and inference agree.
- Downscaling with ``antialias=True`` (the default, and what the reference paper's "bicubic
  downsampling" means in the SR literature) stretches Keys' cubic with ``a = −0.5`` by the scale
  factor, as MATLAB's ``imresize`` and PIL's ``BICUBIC`` do; weights are clipped and
  renormalised at the borders (PIL's rule). ``antialias=False`` uses OpenCV ``INTER_CUBIC``,
  which aliases.

Both directions use the pixel-edge convention: output pixel ``i`` samples input coordinate
``(i + 0.5)·(in/out) − 0.5``, so intrinsics follow ``cx' = (cx + 0.5)·s − 0.5``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from scipy import sparse

__all__ = ["bicubic_resize"]

_A_ANTIALIAS = -0.5


def _keys(x: NDArray[np.float64], a: float) -> NDArray[np.float64]:
    x = np.abs(x)
    near = ((a + 2) * x - (a + 3)) * x * x + 1
    far = ((a * x - 5 * a) * x + 8 * a) * x - 4 * a
    return np.where(x <= 1, near, np.where(x < 2, far, 0.0))


@lru_cache(maxsize=64)
def _weights(in_size: int, out_size: int) -> sparse.csr_matrix:
    """The ``(out, in)`` antialiased resampling matrix along one axis.

    scipy is imported here, not with the module: ``srvo.data`` is on every command's path
    (``srvo vo`` never resamples), and importing ``scipy.sparse`` costs about 21 MB of
    resident memory (scipy 1.17), a tenth of a 640×480 run's peak.
    """
    from scipy import sparse

    scale = in_size / out_size
    stretch = max(scale, 1.0)
    support = 2.0 * stretch
    rows, cols, vals = [], [], []
    for i in range(out_size):
        centre = (i + 0.5) * scale
        lo = max(int(centre - support + 0.5), 0)
        hi = min(int(centre + support + 0.5), in_size)
        j = np.arange(lo, hi)
        w = _keys((j.astype(np.float64) + 0.5 - centre) / stretch, _A_ANTIALIAS)
        w /= w.sum()
        rows += [i] * len(j)
        cols += j.tolist()
        vals += w.tolist()
    return sparse.csr_matrix((vals, (rows, cols)), shape=(out_size, in_size))


def bicubic_resize(
    image: NDArray[np.generic], width: int, height: int, *, antialias: bool = True
) -> NDArray[np.float32]:
    """Resamples a 2-D image to ``width × height`` (float32 out, no rounding or clipping).

    Axes that shrink are filtered with the antialiased kernel (when ``antialias``); axes that
    grow use OpenCV's cubic. A mixed resize does one after the other.

    Raises:
        ValueError: Not a 2-D image, or a non-positive size.
    """
    if image.ndim != 2:
        raise ValueError(f"expected a 2-D (H, W) image, got shape {image.shape}")
    if width < 1 or height < 1:
        raise ValueError(f"output size must be positive, got {width}x{height}")
    src = np.ascontiguousarray(image, dtype=np.float32)
    h, w = src.shape
    if not antialias or (width >= w and height >= h):
        up = np.asarray(cv2.resize(src, (width, height), interpolation=cv2.INTER_CUBIC), np.float32)
        return up
    out: NDArray[np.float32] = src
    if height < h:
        out = np.asarray(_weights(h, height) @ out.astype(np.float64), dtype=np.float32)
    if width < w:
        out = np.asarray((_weights(w, width) @ out.T.astype(np.float64)).T, dtype=np.float32)
    if out.shape != (height, width):  # the other axis grows
        out = np.asarray(
            cv2.resize(np.ascontiguousarray(out), (width, height), interpolation=cv2.INTER_CUBIC),
            dtype=np.float32,
        )
    return np.ascontiguousarray(out)
