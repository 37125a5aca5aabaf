"""The docstring examples of srvo.eval run and pass."""

from __future__ import annotations

import doctest
import importlib

import pytest


@pytest.mark.parametrize(
    "module",
    [
        "srvo.eval",
        "srvo.eval.trajectory",
        "srvo.eval.align",
        "srvo.eval.metrics",
        "srvo.eval.segments",
    ],
)
def test_docstring_examples(module: str) -> None:
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
