"""Timestamp association against evo's rule and the TUM monoVO rule."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from srvo.eval import (
    AssociationError,
    Trajectory,
    associate,
    associate_every,
    read_tum,
)


def _trajectory(stamps: list[float] | np.ndarray) -> Trajectory:
    n = len(stamps)
    return Trajectory(stamps, np.zeros((n, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))


@pytest.mark.parametrize(
    ("gt_name", "est_name", "pairs"),
    [
        ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", 32),
        ("fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt", 118),
    ],
)
def test_reference_pair_counts(
    trajectory_dir: Path, gt_name: str, est_name: str, pairs: int
) -> None:
    association = associate(
        read_tum(trajectory_dir / gt_name, duplicate_timestamps="first"),
        read_tum(trajectory_dir / est_name, duplicate_timestamps="first"),
    )
    assert association.pairs == pairs
    assert association.max_diff_secs == 0.01


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("max_diff", [0.01, 0.004, 0.02])
def test_matches_evo_on_random_stamps(seed: int, max_diff: float) -> None:
    sync = pytest.importorskip("evo.core.sync")
    rng = np.random.default_rng(seed)
    gt_stamps = 100.0 + np.cumsum(rng.uniform(0.005, 0.015, size=400))
    est_stamps = np.sort(rng.uniform(gt_stamps[0] - 0.5, gt_stamps[-1] + 0.5, size=120))
    for gt_s, est_s in ((gt_stamps, est_stamps), (est_stamps, gt_stamps), (gt_stamps, gt_stamps)):
        ours = associate(_trajectory(gt_s), _trajectory(est_s), max_diff_secs=max_diff)
        est_is_short = len(est_s) <= len(gt_s)
        short, long = (est_s, gt_s) if est_is_short else (gt_s, est_s)
        idx_short, idx_long = sync.matching_time_indices(short, long, max_diff)
        if est_is_short:
            np.testing.assert_array_equal(ours.est_indices, idx_short)
            np.testing.assert_array_equal(ours.gt_indices, idx_long)
        else:
            np.testing.assert_array_equal(ours.gt_indices, idx_short)
            np.testing.assert_array_equal(ours.est_indices, idx_long)


@pytest.mark.parametrize("seed", range(4))
def test_pair_counts_match_evo_associate_trajectories(
    seed: int, pair_factory: Callable[..., Any]
) -> None:
    sync = pytest.importorskip("evo.core.sync")
    trajectory = pytest.importorskip("evo.core.trajectory")
    pair = pair_factory(seed)
    gt, est = pair.gt, pair.est

    def to_evo(traj: Trajectory) -> object:
        return trajectory.PoseTrajectory3D(
            positions_xyz=traj.positions,
            orientations_quat_wxyz=np.roll(traj.quaternions_xyzw, 1, axis=1),
            timestamps=traj.timestamps_secs,
        )

    for max_diff in (0.01, 0.005):
        ref_sync, est_sync = sync.associate_trajectories(to_evo(gt), to_evo(est), max_diff=max_diff)
        ours = associate(gt, est, max_diff_secs=max_diff)
        assert 0 < ours.pairs < len(est)
        assert ours.pairs == ref_sync.num_poses == est_sync.num_poses
        gt_m, est_m = ours.apply(gt, est)
        np.testing.assert_array_equal(gt_m.timestamps_secs, ref_sync.timestamps)
        np.testing.assert_array_equal(est_m.timestamps_secs, est_sync.timestamps)


def test_tolerance_is_inclusive_and_ties_pick_the_earlier_stamp() -> None:
    gt = _trajectory([0.0, 1.0, 2.0])
    est = _trajectory([0.5, 2.25])
    assert associate(gt, est, max_diff_secs=0.5).gt_indices.tolist() == [0, 2]
    assert associate(gt, est, max_diff_secs=0.25).gt_indices.tolist() == [2]
    assert associate(gt, est, max_diff_secs=0.25).est_indices.tolist() == [1]


def test_unsorted_stamps() -> None:
    gt = _trajectory([2.0, 0.0, 1.0])
    est = _trajectory([1.001, 2.002])
    association = associate(gt, est)
    assert association.gt_indices.tolist() == [2, 0]


def test_no_overlap_raises() -> None:
    with pytest.raises(AssociationError, match=r"no matching timestamps within 0\.01 s"):
        associate(_trajectory([0.0, 1.0]), _trajectory([5.0, 6.0]))


def test_negative_tolerance_raises() -> None:
    with pytest.raises(ValueError, match="max_diff_secs"):
        associate(_trajectory([0.0]), _trajectory([0.0]), max_diff_secs=-1.0)


def test_associate_every_monovo_rule() -> None:
    gt_stamps = np.linspace(0.0, 0.45, 10)
    est_stamps = gt_stamps[[1, 4, 7]] + np.array([0.0009, -0.0009, 0.0])
    np.testing.assert_array_equal(associate_every(est_stamps, gt_stamps), [1, 4, 7])
    with pytest.raises(AssociationError, match=r"1 of 3 estimated stamps .* within 0.001 s"):
        associate_every(est_stamps + np.array([0.0, 0.0, 0.002]), gt_stamps)
    with pytest.raises(AssociationError, match="no ground-truth"):
        associate_every(est_stamps, np.array([]))
