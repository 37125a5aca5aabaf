"""Fixtures for the srvo.eval tests: reference trajectories and seeded synthetic ones."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from srvo.eval import Trajectory
from srvo.eval.align import quaternions_xyzw_from_rotation_matrices

# Copied into the repository (see fixtures/trajectories/README.md for source and licence).
TRAJECTORY_DIR = Path(__file__).resolve().parent / "fixtures" / "trajectories"

Float64Array = NDArray[np.float64]


def rotation_from_rotvec(rotvec: Float64Array) -> Float64Array:
    """Rodrigues' formula for one rotation vector (radians)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-15:
        return np.eye(3)
    k = rotvec / angle
    hat = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    rotation: Float64Array = np.eye(3) + np.sin(angle) * hat + (1.0 - np.cos(angle)) * hat @ hat
    return rotation


def quaternions_from_rotvecs(rotvecs: Float64Array) -> Float64Array:
    """(n, 3) rotation vectors -> (n, 4) quaternions xyzw."""
    angles = np.linalg.norm(rotvecs, axis=1, keepdims=True)
    safe = np.where(angles > 0.0, angles, 1.0)
    xyz = rotvecs / safe * np.sin(angles / 2.0)
    return np.hstack((xyz, np.cos(angles / 2.0)))


@dataclass(frozen=True)
class SyntheticPair:
    """A ground truth and a noisy, drifting, scaled, rotated estimate of it."""

    gt: Trajectory
    est: Trajectory


def smooth_trajectory(rng: np.random.Generator, stamps: Float64Array) -> Trajectory:
    """A smooth random camera path (sums of sinusoids) with smoothly varying orientation."""
    t = stamps - stamps[0]
    positions = np.zeros((len(t), 3))
    rotvecs = np.zeros((len(t), 3))
    for _ in range(3):
        amplitude = rng.uniform(0.2, 1.5, size=3)
        frequency = rng.uniform(0.05, 0.4, size=3)
        phase = rng.uniform(0.0, 2.0 * np.pi, size=3)
        positions += amplitude * np.sin(2.0 * np.pi * frequency * t[:, None] + phase)
        rotvecs += 0.4 * amplitude * np.cos(2.0 * np.pi * frequency * t[:, None] + phase)
    return Trajectory(stamps, positions, quaternions_from_rotvecs(rotvecs))


def make_pair(
    rng: np.random.Generator,
    *,
    n_gt: int = 900,
    gt_rate_hz: float = 100.0,
    est_every: int = 3,
    jitter_secs: float = 0.013,
    noise: float = 0.02,
    drift: float = 0.001,
    scale: float = 0.37,
) -> SyntheticPair:
    """A GT path and an estimate at a lower rate with stamp jitter, noise, drift and a Sim(3)."""
    gt_stamps = 1_305_031_102.0 + np.arange(n_gt) / gt_rate_hz
    gt = smooth_trajectory(rng, gt_stamps)
    ids = np.arange(5, n_gt + 40, est_every)  # runs past the end of the GT
    ids_in = np.minimum(ids, n_gt - 1)
    est_stamps = gt_stamps[ids_in] + (ids - ids_in) / gt_rate_hz
    est_stamps += rng.uniform(-jitter_secs, jitter_secs, size=len(ids))
    random_walk = np.cumsum(rng.normal(0.0, drift, size=(len(ids), 3)), axis=0)
    true_positions = gt.positions[ids_in] + rng.normal(0.0, noise, size=(len(ids), 3))
    true_positions += random_walk
    rotation = rotation_from_rotvec(rng.normal(0.0, 1.0, size=3))
    translation = rng.normal(0.0, 3.0, size=3)
    est_positions = (true_positions - translation) @ rotation / scale  # R^T (p - t) / s
    world_from_est = rotation_from_rotvec(rng.normal(0.0, 1.0, size=3))
    gt_rot = gt.rotations()[ids_in]
    noise_rot = np.stack([rotation_from_rotvec(rng.normal(0.0, 0.01, 3)) for _ in ids])
    est_rot = world_from_est @ gt_rot @ noise_rot
    est = Trajectory(est_stamps, est_positions, quaternions_xyzw_from_rotation_matrices(est_rot))
    return SyntheticPair(gt, est)


@pytest.fixture
def rng() -> np.random.Generator:
    """Seeded generator."""
    return np.random.default_rng(0)


@pytest.fixture
def pair_factory() -> Callable[..., SyntheticPair]:
    """Builds seeded synthetic (gt, est) pairs: ``pair_factory(seed, **make_pair_kwargs)``."""

    def factory(seed: int, **kwargs: Any) -> SyntheticPair:
        return make_pair(np.random.default_rng(seed), **kwargs)

    return factory


@pytest.fixture(scope="session")
def trajectory_dir() -> Path:
    """The reference trajectories shipped with the tests (``tests/eval/fixtures/trajectories``)."""
    if not TRAJECTORY_DIR.is_dir():
        pytest.fail(f"reference trajectories not found at {TRAJECTORY_DIR}")
    return TRAJECTORY_DIR
