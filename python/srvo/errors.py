"""The exceptions srvo raises.

Engine failures derive from :class:`SrvoError` (defined by the compiled core so Rust and Python
raise the same classes). Bad input is also a :class:`ValueError`, so ``except ValueError`` keeps
working for callers who do not know srvo's classes; a missing file is a
:class:`FileNotFoundError`.
"""

from __future__ import annotations

from pathlib import Path

from srvo._srvo import ConvergenceError, SrvoError

__all__ = [
    "ConvergenceError",
    "InvalidFrameError",
    "ModelOutputError",
    "OutputExistsError",
    "SequenceFormatError",
    "SrvoError",
    "UnsafeOutputError",
    "read_text_lines",
]


class SequenceFormatError(SrvoError, ValueError):
    """A sequence file is malformed or inconsistent with the rest of the sequence.

    Attributes:
        path: The offending file.
        line: 1-based line number, or ``None`` when the problem is not tied to a line.
    """

    def __init__(self, path: str | Path, message: str, *, line: int | None = None) -> None:
        self.path = Path(path)
        self.line = line
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        super().__init__(f"{where}: {message}")


class OutputExistsError(SrvoError, FileExistsError):
    """An output exists and replacing it was not asked for.

    The Python API says ``overwrite=True``; the command line says ``--overwrite``
    (:meth:`cli_message`).

    Attributes:
        path: The existing output.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        super().__init__(f"{self.path} exists (pass overwrite=True to replace it)")

    def cli_message(self) -> str:
        """The same error in the command line's terms."""
        return f"{self.path} exists (use --overwrite to replace it)"


class UnsafeOutputError(SrvoError, ValueError):
    """Writing or replacing an output would destroy data srvo did not write.

    Raised when the output is, contains or is inside an input, when it is a file where a folder
    is expected, or when ``overwrite`` would delete a folder without srvo's marker file.
    """


class InvalidFrameError(SrvoError, ValueError):
    """A frame array breaks the frame convention (dtype, rank, value range, finiteness, size).

    See :mod:`srvo.frames` for the convention.
    """


class ModelOutputError(SrvoError):
    """A model produced NaN or infinite values (a broken or mismatched model file)."""


def read_text_lines(path: Path) -> list[str]:
    """The lines of a UTF-8 text file; a binary or mis-encoded file is a
    :class:`SequenceFormatError` naming the file and the byte offset."""
    try:
        return path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError as error:
        raise SequenceFormatError(
            path, f"not a UTF-8 text file ({error.reason} at byte {error.start})"
        ) from None
