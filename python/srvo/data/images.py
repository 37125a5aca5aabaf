"""Lazy access to the frames of a sequence: an ``images/`` folder or an ``images.zip``.

Entries are sorted by name (as DSO does), PNG or JPEG, grey or colour; colour is converted to
grey with OpenCV's BT.601 weights and 16-bit images are scaled to 8 bits. Nothing is decoded
until a frame is asked for, so a long sequence never sits in memory.
"""

from __future__ import annotations

import threading
import zipfile
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from srvo.errors import SequenceFormatError

__all__ = ["IMAGE_SUFFIXES", "ImageSource", "decode_gray"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
"""File suffixes taken as frames."""


def decode_gray(data: bytes, name: str | Path) -> NDArray[np.uint8]:
    """Decodes an encoded image to an 8-bit grey array.

    Raises:
        SequenceFormatError: The bytes are not a readable image.
    """
    buffer = np.frombuffer(data, dtype=np.uint8)
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED) if buffer.size else None
    if image is None:
        raise SequenceFormatError(name, "unreadable image (not a valid PNG/JPEG)")
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    if image.dtype == np.uint16:
        image = np.round(image.astype(np.float64) / 257.0).astype(np.uint8)
    if image.dtype != np.uint8:
        raise SequenceFormatError(name, f"unsupported pixel type {image.dtype}")
    return np.ascontiguousarray(image)


class ImageSource:
    """The frames of one sequence, read on demand.

    Args:
        root: The sequence folder; ``root/images/`` is used if present, else ``root/images.zip``.

    Raises:
        FileNotFoundError: Neither exists, or it holds no image.
    """

    def __init__(self, root: str | Path) -> None:
        root = Path(root)
        folder, archive = root / "images", root / "images.zip"
        self._zip: zipfile.ZipFile | None = None
        self._lock = threading.Lock()
        if folder.is_dir():
            self.location = folder
            self._files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            self.names = [p.name for p in self._files]
        elif archive.is_file():
            self.location = archive
            try:
                self._zip = zipfile.ZipFile(archive)
            except zipfile.BadZipFile:
                raise SequenceFormatError(archive, "not a valid zip archive") from None
            self.names = sorted(
                n for n in self._zip.namelist() if Path(n).suffix.lower() in IMAGE_SUFFIXES
            )
            self._files = []
        else:
            raise FileNotFoundError(f"no images/ folder or images.zip in {root}")
        if not self.names:
            raise FileNotFoundError(f"no .png/.jpg frames in {self.location}")

    def __len__(self) -> int:
        return len(self.names)

    def path_of(self, index: int) -> Path:
        """Where frame ``index`` lives (inside the archive for a zip)."""
        return self.location / self.names[index]

    def read(self, index: int) -> NDArray[np.uint8]:
        """Decodes frame ``index`` (0-based, negative counts from the end) as 8-bit grey."""
        if not -len(self) <= index < len(self):
            raise IndexError(f"frame {index} out of range for {len(self)} frames")
        if self._zip is None:
            path = self._files[index]
            return decode_gray(path.read_bytes(), path)
        with self._lock:
            data = self._zip.read(self.names[index])
        return decode_gray(data, self.path_of(index))

    def close(self) -> None:
        """Closes the archive, if any."""
        if self._zip is not None:
            self._zip.close()
            self._zip = None
