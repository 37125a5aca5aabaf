"""Fixtures for the data-layer tests: small rendered sequences, made once per session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srvo.data.synth import SynthConfig, synthesize


@pytest.fixture
def rng() -> np.random.Generator:
    """Seed-pinned so tests never flap."""
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def room_sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """8 frames of the room at 160x120 through a pinhole lens."""
    out = tmp_path_factory.mktemp("seq") / "room"
    synthesize(out, SynthConfig(frames=8, width=160, height=120, scene="room", seed=3))
    return out


@pytest.fixture(scope="session")
def fov_sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 raw frames through TUM monoVO's wide FOV lens, with vignetting and exposure drift."""
    out = tmp_path_factory.mktemp("seq") / "fov"
    synthesize(
        out,
        SynthConfig(
            frames=4, width=320, height=256, lens="fov", vignette=0.2, exposure_stops=0.5, seed=1
        ),
    )
    return out
