"""Never NaN, never a crash: the odometry fed generated hostile frame sequences.

A seeded loop (numpy's ``default_rng``) mixes a rendered room with black, saturated, grey,
pure-noise and half-black frames, frames of another scene and sudden 180° turns (the image
rotated by half a turn), alone and in runs of up to 25 frames. Every pose the engine returns,
per frame and in its trajectory, must be finite and rigid; a Rust panic would surface here as
``pyo3_runtime.PanicException`` and fail the test. Low resolution keeps it to a few seconds.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from srvo._srvo import Odometry
from srvo.data import Sequence, SynthConfig, synthesize

WIDTH, HEIGHT = 192, 144
RENDERED = 60
RUNS = 5
FRAMES_PER_RUN = 220

Frame = NDArray[np.float32]


def _frames(root: Path, scene: str, seed: int) -> tuple[list[Frame], Sequence]:
    synthesize(
        root, SynthConfig(frames=RENDERED, width=WIDTH, height=HEIGHT, scene=scene, seed=seed)
    )
    seq = Sequence(root)
    return [seq.rectified(i) for i in range(RENDERED)], seq


@pytest.fixture(scope="module")
def scenes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    base = tmp_path_factory.mktemp("robust")
    room, seq = _frames(base / "room", "room", 1)
    other, _ = _frames(base / "corridor", "corridor", 2)
    return {"room": room, "other": other, "camera": seq.rectifier.output}


def _hostile(rng: np.random.Generator, clean: Frame, other: Frame) -> Callable[[], Frame]:
    """One kind of bad frame, drawn once for a whole run of them."""
    kind = int(rng.integers(7))
    if kind == 0:
        return lambda: np.zeros_like(clean)
    if kind == 1:
        return lambda: np.full_like(clean, 255.0)
    if kind == 2:
        level = float(rng.uniform(0, 255))
        return lambda: np.full_like(clean, level)
    if kind == 3:
        return lambda: rng.uniform(0, 255, clean.shape).astype(np.float32)
    if kind == 4:

        def half_black() -> Frame:
            frame = clean.copy()
            frame[: HEIGHT // 2] = 0.0
            return frame

        return half_black
    if kind == 5:
        return lambda: other.copy()
    return lambda: np.ascontiguousarray(clean[::-1, ::-1])  # a 180° turn


def _assert_rigid(pose: NDArray[np.float64], where: str) -> None:
    assert np.isfinite(pose).all(), f"{where}: non-finite pose\n{pose}"
    rotation = pose[:3, :3]
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-6, err_msg=where)
    assert abs(np.linalg.det(rotation) - 1.0) < 1e-6, where
    np.testing.assert_array_equal(pose[3], [0.0, 0.0, 0.0, 1.0], err_msg=where)


@pytest.mark.parametrize("run", range(RUNS))
def test_generated_hostile_frames_never_give_nan_or_a_crash(
    scenes: dict[str, object], run: int
) -> None:
    room: list[Frame] = scenes["room"]  # type: ignore[assignment]
    other: list[Frame] = scenes["other"]  # type: ignore[assignment]
    rng = np.random.default_rng(100 + run)
    config = {"preset": "fast", "recovery_frames": int(rng.integers(0, 12))}
    odometry = Odometry(scenes["camera"], config)  # type: ignore[arg-type]
    exposure = 10.0 if run % 2 else None
    cursor, step = 0, 1
    bad_left, make_bad = 0, None
    segments: list[int] = []
    statuses: set[str] = set()
    for i in range(FRAMES_PER_RUN):
        # The clean stream plays the render back and forth (a reversal is a sudden stop).
        if not 0 <= cursor + step < RENDERED:
            step = -step
        cursor += step
        clean = room[cursor]
        if bad_left == 0 and rng.uniform() < 0.08:
            bad_left = int(rng.choice([1, 1, 2, 5, 25]))
            make_bad = _hostile(rng, clean, other[cursor])
        if bad_left > 0 and make_bad is not None:
            frame, bad_left = make_bad(), bad_left - 1
        else:
            frame = clean
        result = odometry.track(frame, i / 30.0, exposure)
        _assert_rigid(result.pose, f"run {run} frame {i} ({result.status})")
        assert result.index == i
        assert result.status in {"initializing", "tracking", "lost"}
        assert (result.loss_reason is not None) == (result.status == "lost") or (
            result.status == "initializing"
        )
        statuses.add(result.status)
        segments.append(result.segment)
    assert segments == sorted(segments), "segments must never go back"
    assert "lost" in statuses, "the hostile frames must be noticed"
    indices, _, poses = odometry.trajectory()
    assert len(indices) == len(odometry.trajectory_segments())
    for k, pose in zip(indices, poses, strict=True):
        _assert_rigid(pose, f"run {run} trajectory frame {k}")
    assert len(indices) > 0
    assert odometry.num_frames == FRAMES_PER_RUN
