"""Photometric calibration: inverse response (``pcalib.txt``) and vignette (``vignette.png``).

Correction follows DSO: ``I = G⁻¹[raw] / V`` at the raw resolution, before geometric
rectification; dividing by the exposure time is left to the caller (odometry models it).
``pcalib.txt`` is one line of 256 strictly increasing values, rescaled to ``0..255``;
``vignette.png`` is 8 or 16 bit at the raw size, normalised by its maximum.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from srvo.errors import SequenceFormatError, read_text_lines

__all__ = [
    "PhotometricCalibration",
    "pcalib_text",
    "read_pcalib",
    "read_vignette",
    "write_pcalib",
    "write_vignette",
]

_RESPONSE_SIZE = 256


def read_pcalib(path: str | Path) -> NDArray[np.float32]:
    """Reads an inverse response ``G⁻¹`` and rescales it to ``[0, 255]``.

    Raises:
        FileNotFoundError: No such file.
        SequenceFormatError: Not 256 finite, strictly increasing values.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"photometric calibration not found: {path}")
    lines = [ln for ln in read_text_lines(path) if ln.strip()]
    tokens = lines[0].split() if lines else []
    if len(tokens) != _RESPONSE_SIZE:
        raise SequenceFormatError(
            path, f"expected {_RESPONSE_SIZE} values, got {len(tokens)}", line=1
        )
    try:
        g = np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        raise SequenceFormatError(path, f"expected {_RESPONSE_SIZE} numbers", line=1) from None
    if not np.all(np.isfinite(g)) or not np.all(np.diff(g) > 0):
        raise SequenceFormatError(
            path, "the inverse response must be finite and strictly increasing", line=1
        )
    rescaled: NDArray[np.float32] = (255.0 * (g - g[0]) / (g[-1] - g[0])).astype(np.float32)
    return rescaled


def pcalib_text(inverse_response: NDArray[np.floating]) -> str:
    """The text of a ``pcalib.txt``: 256 inverse-response values on one line.

    Raises:
        ValueError: Not ``(256,)`` values.
    """
    values = np.asarray(inverse_response, dtype=np.float64)
    if values.shape != (_RESPONSE_SIZE,):
        raise ValueError(f"expected ({_RESPONSE_SIZE},) inverse response, got {values.shape}")
    return " ".join(repr(float(v)) for v in values) + "\n"


def write_pcalib(path: str | Path, inverse_response: NDArray[np.floating]) -> None:
    """Writes 256 inverse-response values on one line."""
    Path(path).write_text(pcalib_text(inverse_response))


def read_vignette(path: str | Path) -> NDArray[np.float32]:
    """Reads a vignette image and normalises it by its maximum.

    Raises:
        FileNotFoundError: No such file.
        SequenceFormatError: Unreadable, not single-channel, or not positive everywhere.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"vignette not found: {path}")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2:
        raise SequenceFormatError(path, "expected a single-channel 8- or 16-bit PNG")
    v = image.astype(np.float32)
    if v.max() <= 0:
        raise SequenceFormatError(path, "vignette is zero everywhere")
    if v.min() <= 0:
        y, x = (int(i) for i in np.argwhere(v <= 0)[0])
        raise SequenceFormatError(
            path,
            f"vignette is zero at {int((v <= 0).sum())} pixels (first at x={x}, y={y}); "
            "it must be positive everywhere (frames are divided by it)",
        )
    normalised: NDArray[np.float32] = v / v.max()
    return normalised


def write_vignette(path: str | Path, vignette: NDArray[np.floating]) -> None:
    """Writes a vignette in ``(0, 1]`` as a 16-bit PNG."""
    v = np.asarray(vignette, dtype=np.float64)
    if v.ndim != 2 or not np.all(np.isfinite(v)) or v.min() <= 0 or v.max() > 1:
        raise ValueError("vignette must be a 2-D array with values in (0, 1]")
    if not cv2.imwrite(str(path), np.round(v * 65535.0).astype(np.uint16)):
        raise OSError(f"could not write {path}")


@dataclass(frozen=True, eq=False)
class PhotometricCalibration:
    """Inverse response and vignette of a camera; either may be absent (identity).

    Attributes:
        inverse_response: ``(256,)`` values in ``[0, 255]``, or ``None`` for a linear response.
        vignette: ``(H, W)`` attenuation in ``(0, 1]`` at the raw size, or ``None``.
    """

    inverse_response: NDArray[np.float32] | None = None
    vignette: NDArray[np.float32] | None = None

    def correct(self, raw: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Maps a raw 8-bit frame to irradiance ``G⁻¹[raw] / V`` (float32).

        Raises:
            ValueError: ``raw`` is not uint8 or not the vignette's size.
        """
        if raw.dtype != np.uint8 or raw.ndim != 2:
            raise ValueError(f"expected (H, W) uint8 frame, got {raw.dtype} {raw.shape}")
        if self.inverse_response is None:
            irradiance = raw.astype(np.float32)
        else:
            irradiance = self.inverse_response[raw]
        if self.vignette is not None:
            if self.vignette.shape != raw.shape:
                raise ValueError(
                    f"frame {raw.shape} does not match the vignette {self.vignette.shape}"
                )
            irradiance = irradiance / self.vignette
        return np.ascontiguousarray(irradiance, dtype=np.float32)
