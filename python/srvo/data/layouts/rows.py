"""Line-numbered parsing shared by the layout readers: every error names the file and line."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from srvo.data.images import ImageSource, decode_gray
from srvo.errors import SequenceFormatError

__all__ = ["ImageFiles", "Row", "check_increasing", "parse_float", "parse_int", "read_rows"]

Row = tuple[int, list[str]]
"""A 1-based line number and the line's fields."""


def read_rows(path: Path, *, expected: str, columns: range, sep: str | None = None) -> list[Row]:
    """The non-blank, non-``#`` lines of ``path`` split into fields.

    Args:
        path: The file.
        expected: What a row holds, for error messages (``"'timestamp filename'"``).
        columns: Accepted field counts.
        sep: Field separator (``","`` for CSV); whitespace when ``None``.

    Raises:
        FileNotFoundError: No such file.
        SequenceFormatError: A row with a field count outside ``columns``, or no rows at all.
    """
    if not path.is_file():
        raise FileNotFoundError(f"file not found: {path}")
    rows: list[Row] = []
    for line_no, line in enumerate(path.read_text(encoding="utf-8-sig").splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = [f.strip() for f in text.split(sep)] if sep else text.split()
        if len(fields) not in columns:
            raise SequenceFormatError(
                path, f"expected {expected}, got {len(fields)} values: {text!r}", line=line_no
            )
        rows.append((line_no, fields))
    if not rows:
        raise SequenceFormatError(path, f"no rows, expected lines of {expected}")
    return rows


def parse_float(path: Path, line_no: int, field: str, what: str) -> float:
    """A finite float, or an error naming the file, line and field."""
    try:
        value = float(field)
    except ValueError:
        raise SequenceFormatError(
            path, f"expected a number for {what}, got {field!r}", line=line_no
        ) from None
    if not math.isfinite(value):
        raise SequenceFormatError(path, f"non-finite {what} {field!r}", line=line_no)
    return value


def parse_int(path: Path, line_no: int, field: str, what: str) -> int:
    """An integer, or an error naming the file, line and field."""
    try:
        return int(field)
    except ValueError:
        raise SequenceFormatError(
            path, f"expected an integer for {what}, got {field!r}", line=line_no
        ) from None


def check_increasing(path: Path, line_numbers: list[int], stamps: NDArray[np.float64]) -> None:
    """Raises at the first timestamp that does not increase (frames must be in time order)."""
    bad = np.flatnonzero(np.diff(stamps) <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        raise SequenceFormatError(
            path,
            f"timestamps must increase: {stamps[i]!r} after {stamps[i - 1]!r}",
            line=line_numbers[i],
        )


class ImageFiles(ImageSource):
    """Frames listed by a layout's index file (``rgb.txt``, ``data.csv``), in that order.

    Args:
        location: The folder the frames live in (for messages).
        files: One path per frame.
        index: The file that listed them.
        line_numbers: The line of ``index`` naming each frame.

    Raises:
        SequenceFormatError: A listed frame does not exist (naming the index file and line).
    """

    def __init__(
        self, location: Path, files: list[Path], index: Path, line_numbers: list[int]
    ) -> None:
        for path, line_no in zip(files, line_numbers, strict=True):
            if not path.is_file():
                raise SequenceFormatError(index, f"image {path} not found", line=line_no)
        if not files:
            raise FileNotFoundError(f"no frames listed in {index}")
        self.location = location
        self._paths = list(files)
        self.names = [p.name for p in files]

    def __len__(self) -> int:
        return len(self._paths)

    def path_of(self, index: int) -> Path:
        """The file of frame ``index``."""
        return self._paths[index]

    def read(self, index: int) -> NDArray[np.uint8]:
        """Decodes frame ``index`` (0-based, negative counts from the end) as 8-bit grey."""
        if not -len(self) <= index < len(self):
            raise IndexError(f"frame {index} out of range for {len(self)} frames")
        path = self._paths[index]
        return decode_gray(path.read_bytes(), path)

    def close(self) -> None:
        """Nothing to release."""
