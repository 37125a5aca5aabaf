"""Exceptions raised by :mod:`srvo.eval`.

Every error is a :class:`srvo.errors.SrvoError` (the package's one root) and a
:class:`ValueError`, so that callers that only care about "bad input" can catch one type; a
missing file raises the built-in :class:`FileNotFoundError` instead.
"""

from __future__ import annotations

from srvo.errors import SrvoError

__all__ = ["AlignmentError", "AssociationError", "TrajectoryFormatError"]


class TrajectoryFormatError(SrvoError, ValueError):
    """A trajectory file or array is malformed.

    The message names the file and the 1-based line number (for files) and says what was
    expected, e.g. ``"est.tum:12: expected 8 entries 'timestamp tx ty tz qx qy qz qw', got 7"``.
    """


class AlignmentError(SrvoError, ValueError):
    """An alignment is degenerate.

    Raised for fewer than 3 matched positions, or when the cross-covariance of the centred
    positions has rank < 2 (all positions identical or collinear), where the rotation is not
    determined.
    """


class AssociationError(SrvoError, ValueError):
    """Two trajectories share no timestamps within the allowed difference."""
