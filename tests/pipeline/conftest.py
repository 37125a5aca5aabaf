"""Fixtures for the pipeline tests: the ``tiny`` suite's render and one degraded copy."""

from __future__ import annotations

from pathlib import Path

import pytest

from srvo.data.degrade import DegradeConfig, degrade_sequence
from srvo.data.synth import SynthConfig, synthesize

#: The tiny suite's render: 176x132 is about the smallest size the odometry takes (3 levels).
RENDER = SynthConfig(frames=12, width=176, height=132, scene="room", seed=0)
#: Its paper-style degradation at half size (SR x2 brings it back to 176x132).
DEGRADE = DegradeConfig(88, 66, noise=0.004, seed=7, camera="paper")


@pytest.fixture(scope="session")
def render(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 12-frame 176x132 render with ground truth."""
    out = tmp_path_factory.mktemp("pipeline") / "render"
    synthesize(out, RENDER)
    return out


@pytest.fixture(scope="session")
def degraded(render: Path) -> Path:
    """The render recorded at 88x66 with 0.4 % salt-and-pepper (``srvo degrade``)."""
    out = render.parent / "88x66"
    degrade_sequence(render, out, DEGRADE)
    return out


#: Frames written black in :func:`blackout` (a 40-frame 176x132 room, seed 1).
BLACK = range(12, 20)


@pytest.fixture(scope="session")
def blackout(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """40 frames of the room at 176x132 with frames 12-19 black (tracking is lost there)."""
    import cv2
    import numpy as np

    out = tmp_path_factory.mktemp("pipeline") / "blackout"
    synthesize(out, SynthConfig(frames=40, width=176, height=132, scene="room", seed=1))
    for i in BLACK:
        path = out / "images" / f"{i:05d}.png"
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert image is not None
        assert cv2.imwrite(str(path), np.zeros_like(image))
    return out
