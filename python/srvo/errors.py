"""The exceptions srvo raises.

Engine failures derive from :class:`SrvoError` (defined by the compiled core so Rust and Python
raise the same classes). Bad input is also a :class:`ValueError`, so ``except ValueError`` keeps
working for callers who do not know srvo's classes; a missing file is a
:class:`FileNotFoundError`.
"""

from __future__ import annotations

from pathlib import Path

from srvo._srvo import ConvergenceError, SrvoError

__all__ = ["ConvergenceError", "SequenceFormatError", "SrvoError"]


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
