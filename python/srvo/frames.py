"""The one frame convention of the whole API.

A frame is a 2-D ``(H, W)`` grey numpy array, either

- ``uint8``: 8-bit intensities ``0..255`` (what :meth:`srvo.data.Sequence.frame` returns), or
- ``float32`` / ``float64``: intensities **on the same 0–255 scale** (what
  :meth:`srvo.data.Sequence.rectified` returns), never ``0–1``. Values must be finite.

Photometric correction divides by the vignette, so a corrected float frame may exceed 255;
functions that need the sensor's range (super-resolution, whose models learnt 8-bit frames)
require ``0 ≤ value ≤ 255`` and say so. :func:`check_frame` is the single check every entry
point runs; it also enforces :mod:`srvo.limits`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from srvo.errors import InvalidFrameError
from srvo.limits import check_image_size

__all__ = ["FLOAT_FRAME_MAX", "check_frame", "unit_float_from_frame"]

FLOAT_FRAME_MAX = 255.0
"""The white level of a float frame (float frames use the uint8 scale)."""


def check_frame(
    frame: Any, what: str = "frame", *, max_value: float | None = FLOAT_FRAME_MAX
) -> NDArray[Any]:
    """Checks ``frame`` against the convention; returns it (uint8, float32 or float64).

    Args:
        frame: The array.
        what: How the message names it (``"frame 12"``, ``"images/00012.png"``).
        max_value: Largest allowed float value (``None``: no upper bound).

    Raises:
        TypeError: Not a numpy array.
        InvalidFrameError: Wrong rank, dtype or size, or a NaN, infinite or out-of-range value;
            the message gives the value and where it is.
    """
    if not isinstance(frame, np.ndarray):
        raise TypeError(f"{what}: expected a numpy array, got {type(frame).__name__}")
    if frame.ndim != 2:
        raise InvalidFrameError(
            f"{what}: expected a 2-D (H, W) grey frame, got shape {frame.shape}"
        )
    try:
        check_image_size(frame.shape[1], frame.shape[0], what)
    except ValueError as error:
        raise InvalidFrameError(str(error)) from None
    if frame.dtype == np.uint8:
        return frame
    if frame.dtype not in (np.float32, np.float64):
        raise InvalidFrameError(f"{what}: expected uint8 or float32/float64, got {frame.dtype}")
    finite = np.isfinite(frame)
    if not finite.all():
        y, x = (int(v) for v in np.argwhere(~finite)[0])
        raise InvalidFrameError(
            f"{what}: {int((~finite).sum())} non-finite values "
            f"(first {frame[y, x]} at x={x}, y={y})"
        )
    low, high = float(frame.min()), float(frame.max())
    if low < 0.0 or (max_value is not None and high > max_value):
        span = f"[0, {max_value:g}]" if max_value is not None else "[0, inf)"
        raise InvalidFrameError(
            f"{what}: values span [{low:g}, {high:g}], expected {span}: float frames use the "
            "0-255 scale of uint8 frames (not 0-1)"
            + (
                ", and photometrically corrected frames may exceed 255 (use photometric=False)"
                if max_value is not None and high > max_value
                else ""
            )
        )
    return frame


def unit_float_from_frame(frame: Any, what: str = "frame") -> NDArray[np.float32]:
    """A checked frame (uint8 or 0–255 float) as float32 on ``[0, 1]``, for SR models."""
    checked = check_frame(frame, what)
    return np.ascontiguousarray(checked, dtype=np.float32) / np.float32(FLOAT_FRAME_MAX)
