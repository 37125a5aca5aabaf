"""Lazy access to the frames of a sequence: an ``images/`` folder or an ``images.zip``.

Entries are sorted in natural order (``2.png`` before ``10.png``; digits compare as numbers), and
names that differ only in zero padding (``1.png`` and ``01.png``) are refused as ambiguous. PNG or
JPEG, grey or colour; colour is converted to
grey with OpenCV's BT.601 weights and 16-bit images are scaled to 8 bits. Nothing is decoded
until a frame is asked for, so a long sequence never sits in memory.
"""

from __future__ import annotations

import itertools
import re
import struct
import threading
import zipfile
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from srvo.errors import SequenceFormatError
from srvo.limits import check_image_size

__all__ = ["IMAGE_SUFFIXES", "ImageSource", "decode_gray", "natural_sort"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
"""File suffixes taken as frames."""


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_DIGITS = re.compile(r"(\d+)")


def _natural_key(name: str) -> tuple[tuple[int, int | str], ...]:
    parts = _DIGITS.split(name)
    return tuple((1, int(p)) if i % 2 else (0, p) for i, p in enumerate(parts))


def natural_sort(names: Iterable[str], where: str | Path = "images") -> list[str]:
    """Sorts frame names so that digit runs compare as numbers (``2.png < 10.png``).

    Raises:
        SequenceFormatError: Two names have the same order (``1.png`` / ``01.png``).

    Examples:
        >>> natural_sort(["10.png", "2.png", "0.png"])
        ['0.png', '2.png', '10.png']
    """
    ordered = sorted(names, key=lambda n: (_natural_key(n), n))
    for a, b in itertools.pairwise(ordered):
        if _natural_key(a) == _natural_key(b):
            raise SequenceFormatError(
                where, f"frame names {a!r} and {b!r} are ambiguous (same number, different padding)"
            )
    return ordered


def decode_gray(data: bytes, name: str | Path) -> NDArray[np.uint8]:
    """Decodes an encoded image to an 8-bit grey array.

    Raises:
        SequenceFormatError: The bytes are not a readable image.
    """
    if data[:8] == _PNG_SIGNATURE and len(data) >= 24 and data[12:16] == b"IHDR":
        width, height = struct.unpack(">II", data[16:24])  # checked before decoding allocates
        try:
            check_image_size(width, height, "PNG header")
        except ValueError as error:
            raise SequenceFormatError(name, str(error)) from None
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
            names = [p.name for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
            self.names = natural_sort(names, folder)
            self._files = [folder / n for n in self.names]
        elif archive.is_file():
            self.location = archive
            try:
                self._zip = zipfile.ZipFile(archive)
            except zipfile.BadZipFile:
                raise SequenceFormatError(archive, "not a valid zip archive") from None
            self.names = natural_sort(
                (n for n in self._zip.namelist() if Path(n).suffix.lower() in IMAGE_SUFFIXES),
                archive,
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
            try:
                data = self._zip.read(self.names[index])
            except (zipfile.BadZipFile, NotImplementedError, RuntimeError, EOFError, OSError) as e:
                # corrupt member (CRC), unsupported compression (Deflate64), encryption
                raise SequenceFormatError(
                    self.path_of(index), f"cannot read from zip: {e}"
                ) from None
        return decode_gray(data, self.path_of(index))

    def close(self) -> None:
        """Closes the archive, if any."""
        if self._zip is not None:
            self._zip.close()
            self._zip = None
