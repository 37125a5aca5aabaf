"""Fixtures for the bad-input catalogue: one tiny rendered sequence and tree checksums."""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from srvo.data.synth import SynthConfig, synthesize

TINY = SynthConfig(frames=3, width=48, height=36, seed=3)
"""The render every case starts from (a few milliseconds)."""


def tree_checksums(root: Path) -> dict[str, str]:
    """SHA-256 of every file under ``root`` (and a marker for each folder), by relative path."""
    sums: dict[str, str] = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_symlink():
            sums[rel] = f"link:{path.readlink()}"
        elif path.is_dir():
            sums[rel] = "dir"
        else:
            sums[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return sums


@pytest.fixture(scope="session")
def tiny_render(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 48x36, 3-frame synthetic sequence written by srvo (with its marker)."""
    root = tmp_path_factory.mktemp("render") / "seq"
    synthesize(root, TINY)
    return root


@pytest.fixture
def work(tmp_path: Path, tiny_render: Path) -> Path:
    """A fresh folder holding ``seq/`` (a copy of :func:`tiny_render`)."""
    shutil.copytree(tiny_render, tmp_path / "seq")
    return tmp_path


Checksums = Callable[[Path], dict[str, str]]


@pytest.fixture
def checksums() -> Checksums:
    """:func:`tree_checksums` (tests import nothing from conftest: importlib mode)."""
    return tree_checksums
