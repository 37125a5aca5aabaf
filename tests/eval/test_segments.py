"""Segmented runs: the sidecar file and the per-segment Sim(3) ATE (srvo.eval.segments)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srvo.cli import main
from srvo.eval import (
    Trajectory,
    TrajectoryFormatError,
    ate,
    ranking_key,
    read_segments,
    segmented_ate,
    segments_path,
    write_segments,
    write_tum,
)

N = 40


def _gt() -> Trajectory:
    t = np.arange(N) / 30.0
    xyz = np.stack((np.cos(t), np.sin(2 * t), 0.3 * t), axis=1)
    return Trajectory(t, xyz, np.tile([0.0, 0.0, 0.0, 1.0], (N, 1)))


def _two_scales(gt: Trajectory, split: int) -> Trajectory:
    # Two segments with different scales and origins, as two monocular maps give.
    xyz = gt.positions.copy()
    xyz[:split] = 2.0 * xyz[:split]
    xyz[split:] = 0.5 * xyz[split:] + [1.0, -2.0, 0.5]
    return Trajectory(gt.timestamps_secs, xyz, gt.quaternions_xyzw)


def test_every_segment_is_aligned_on_its_own() -> None:
    gt = _gt()
    est = _two_scales(gt, 25)
    segments = np.array([0] * 25 + [1] * 15)
    result = segmented_ate(gt, est, segments)
    assert result.pooled_rmse < 1e-9
    assert result.longest == 0
    assert result.frames_per_segment == {0: 25, 1: 15}
    assert result.completeness == 1.0
    assert not result.failed
    # One alignment over both would charge the run for the scale change.
    assert ate(gt, est).rmse > 0.05


def test_a_run_that_recovers_ranks_above_one_that_dies() -> None:
    gt = _gt()
    noisy = Trajectory(
        gt.timestamps_secs,
        gt.positions + np.random.default_rng(0).normal(0, 1e-3, gt.positions.shape),
        gt.quaternions_xyzw,
    )
    # Dies after 20 frames (accurate while it lasted); recovers in a second segment.
    died = segmented_ate(gt, _two_scales(gt, 25).select(np.arange(20)), np.zeros(20))
    recovered = segmented_ate(gt, _two_scales(noisy, 25), np.array([0] * 25 + [1] * 15))
    assert died.failed and not recovered.failed
    assert died.rmse < recovered.rmse  # the dead run is more accurate on what it tracked ...
    assert ranking_key(recovered) < ranking_key(died)  # ... and still ranks last


def test_short_segments_are_counted_but_not_aligned() -> None:
    gt = _gt()
    segments = np.array([0] * 38 + [1] * 2)
    result = segmented_ate(gt, _two_scales(gt, 38), segments)
    assert set(result.per_segment) == {0}
    assert result.frames_per_segment[1] == 2
    assert result.to_dict()["segments"] == 2


def test_one_segment_id_per_pose() -> None:
    gt = _gt()
    with pytest.raises(ValueError, match="segment ids"):
        segmented_ate(gt, gt, np.zeros(3))


def test_sidecar_round_trip_and_errors(tmp_path: Path) -> None:
    path = segments_path(tmp_path / "traj.txt")
    assert path.name == "traj.segments.txt"
    stamps = np.array([0.0, 0.5, 1.25])
    write_segments(path, stamps, [0, 0, 3])
    lines = path.read_text().splitlines()
    assert lines[0] == "# timestamp segment"
    assert lines[1] == "0.000000000 0"
    got_stamps, got_segments = read_segments(path)
    np.testing.assert_array_equal(got_stamps, stamps)
    np.testing.assert_array_equal(got_segments, [0, 0, 3])
    (tmp_path / "bad.txt").write_text("0.0 0 1\n")
    with pytest.raises(TrajectoryFormatError, match=r"bad\.txt:1"):
        read_segments(tmp_path / "bad.txt")
    with pytest.raises(ValueError, match="non-negative"):
        write_segments(path, stamps, [0, -1, 0])


def test_srvo_ate_segments(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gt = _gt()
    est = _two_scales(gt, 25)
    write_tum(tmp_path / "gt.txt", gt)
    write_tum(tmp_path / "est.txt", est)
    sidecar = segments_path(tmp_path / "est.txt")
    write_segments(sidecar, est.timestamps_secs, [0] * 25 + [1] * 15)
    args = ["ate", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--segments"]
    assert main([*args, str(sidecar)]) == 0
    out = capsys.readouterr().out
    assert "segment 0: rmse 0.000000 m" in out
    assert "(ok)" in out
    write_segments(sidecar, est.timestamps_secs[:5], [0] * 5)
    assert main([*args, str(sidecar)]) == 1
    assert "not those of" in capsys.readouterr().err
