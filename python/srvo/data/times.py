"""``times.txt``: one line per image, ``id timestamp_secs [exposure_ms]``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from srvo.errors import SequenceFormatError, read_text_lines

__all__ = ["FrameTimes", "read_times", "write_times"]


@dataclass(frozen=True, eq=False)
class FrameTimes:
    """Per-frame timing of a sequence.

    Attributes:
        ids: ``(n,)`` frame ids as written in the file.
        timestamps_secs: ``(n,)`` strictly increasing timestamps, seconds.
        exposures_ms: ``(n,)`` exposure times in milliseconds, or ``None`` when the file has none
            (cheap cameras do not report them).
    """

    ids: NDArray[np.int64]
    timestamps_secs: NDArray[np.float64]
    exposures_ms: NDArray[np.float64] | None

    def __len__(self) -> int:
        return len(self.timestamps_secs)


def read_times(path: str | Path) -> FrameTimes:
    """Reads a ``times.txt``; ``#`` lines and blank lines are skipped.

    Raises:
        FileNotFoundError: No such file.
        SequenceFormatError: A malformed line, a mix of lines with and without exposure, a
            non-positive exposure or a timestamp that does not increase (naming the line).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"times file not found: {path}")
    ids: list[int] = []
    stamps: list[float] = []
    exposures: list[float] = []
    with_exposure: bool | None = None
    for line_no, line in enumerate(read_text_lines(path), start=1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        if len(tokens) not in (2, 3):
            raise SequenceFormatError(
                path,
                f"expected 'id timestamp [exposure_ms]', got {len(tokens)} values",
                line=line_no,
            )
        try:
            frame_id = int(tokens[0])
            stamp = float(tokens[1])
            exposure = float(tokens[2]) if len(tokens) == 3 else math.nan
        except ValueError:
            raise SequenceFormatError(
                path,
                f"expected 'id timestamp [exposure_ms]' numbers, got {line.strip()!r}",
                line=line_no,
            ) from None
        if not math.isfinite(stamp):
            raise SequenceFormatError(path, f"non-finite timestamp {tokens[1]!r}", line=line_no)
        has = len(tokens) == 3
        if with_exposure is None:
            with_exposure = has
        elif with_exposure != has:
            raise SequenceFormatError(
                path, "some lines have an exposure and some do not", line=line_no
            )
        if has and not (math.isfinite(exposure) and exposure > 0):
            raise SequenceFormatError(
                path, f"exposure must be positive, got {tokens[2]!r}", line=line_no
            )
        if stamps and stamp <= stamps[-1]:
            raise SequenceFormatError(
                path, f"timestamps must increase: {stamp!r} after {stamps[-1]!r}", line=line_no
            )
        ids.append(frame_id)
        stamps.append(stamp)
        exposures.append(exposure)
    return FrameTimes(
        np.asarray(ids, dtype=np.int64),
        np.asarray(stamps, dtype=np.float64),
        np.asarray(exposures, dtype=np.float64) if with_exposure else None,
    )


def write_times(path: str | Path, times: FrameTimes) -> None:
    """Writes ``times.txt`` with full-precision values (write → read is exact)."""
    lines = []
    for i in range(len(times)):
        line = f"{int(times.ids[i])} {float(times.timestamps_secs[i])!r}"
        if times.exposures_ms is not None:
            line += f" {float(times.exposures_ms[i])!r}"
        lines.append(line)
    Path(path).write_text("\n".join(lines) + "\n")
