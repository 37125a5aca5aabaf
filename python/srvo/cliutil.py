"""Argument types shared by every ``srvo`` sub-command (no sub-command imports :mod:`srvo.cli`).

Each type *rejects* an out-of-range value with a message naming it (argparse turns that into
``srvo CMD: error: argument --x: ...`` and exit code 2); none replaces a bad value by a default.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable

from srvo.limits import check_image_size

__all__ = [
    "device",
    "float_range",
    "int_range",
    "parse_size",
    "positive_float",
    "positive_int",
]

_DEVICE_RE = re.compile(r"cpu|cuda(:\d+)?")


def parse_size(text: str) -> tuple[int, int]:
    """Parses ``WxH`` (e.g. ``640x480``) within the limits of :mod:`srvo.limits`."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT such as 640x480, got {text!r}"
        ) from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    try:
        check_image_size(w, h, f"size {text!r}")
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return w, h


def int_range(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """An argparse type for integers in ``[low, high]`` (either bound optional)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{value} is out of range {_describe(low, high)}")
        return value

    parse.__name__ = "integer"
    return parse


def float_range(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> Callable[[str], float]:
    """An argparse type for finite floats in ``[low, high]`` (``(`` / ``)`` when open)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        bad_low = low is not None and (value <= low if low_open else value < low)
        bad_high = high is not None and (value >= high if high_open else value > high)
        if bad_low or bad_high:
            span = _describe(low, high, low_open=low_open, high_open=high_open)
            raise argparse.ArgumentTypeError(f"{value:g} is out of range {span}")
        return value

    parse.__name__ = "number"
    return parse


def _describe(
    low: float | None, high: float | None, *, low_open: bool = False, high_open: bool = False
) -> str:
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    a = "-inf" if low is None else f"{low:g}"
    b = "inf" if high is None else f"{high:g}"
    return f"{left}{a}, {b}{right}"


positive_int = int_range(1)
"""Integers >= 1."""
positive_float = float_range(0.0, low_open=True)
"""Finite floats > 0."""


def device(text: str) -> str:
    """``cpu``, ``cuda`` or ``cuda:N``."""
    if not _DEVICE_RE.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected cpu, cuda or cuda:N, got {text!r}")
    return text


def add_sr_backend_option(group: argparse._ActionsContainer, help_text: str) -> None:
    """``--sr-backend auto|onnxruntime|openvino`` (default ``auto``), as every command that runs
    a learned SR model takes it; ``help_text`` says what ``auto`` means there."""
    from srvo.sr.backends import BACKENDS

    group.add_argument("--sr-backend", choices=("auto", *BACKENDS), default="auto", help=help_text)
