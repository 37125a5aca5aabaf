"""ATE, RPE, monoVO drift, completeness and ranking: reference numbers and evo parity."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from srvo.eval import (
    AlignmentError,
    AlignMethod,
    AssociationError,
    Trajectory,
    ate,
    error_stats,
    is_failed,
    monovo_drift,
    ranking_key,
    read_groundtruth_sync,
    read_tum,
    rpe,
)
from srvo.eval.align import quaternions_xyzw_from_rotation_matrices
from srvo.eval.trajectory import rotation_matrices_from_quaternions_xyzw

# Rows 1-2 of tests/eval/fixtures/trajectories/README.md (evo 1.38.1, evo_ape tum GT EST -as / -a).
REFERENCE_ROWS = [
    pytest.param(
        "freiburg1_xyz-groundtruth.txt",
        "freiburg1_xyz-ORB_kf_mono.txt",
        {
            "pairs": 32,
            "sim3_scale": 1.1056223637,
            "sim3_rmse": 0.009755,
            "se3_rmse": 0.024302,
            "paper_scale": 1.1064494192,
            "paper_rmse": 0.009756,
            "sim3_stats": {
                "max": 0.027924,
                "mean": 0.008219,
                "median": 0.007909,
                "min": 0.001877,
                "sse": 0.003045,
                "std": 0.005254,
            },
        },
        id="fr1_xyz",
    ),
    pytest.param(
        "fr2_desk_groundtruth.txt",
        "fr2_desk_ORB_kf_mono.txt",
        {
            "pairs": 118,
            "sim3_scale": 2.2280217536,
            "sim3_rmse": 0.007729,
            "se3_rmse": 0.939049,
            "paper_scale": 2.2273357630,
            "paper_rmse": 0.007747,
            "sim3_stats": {
                "max": 0.015689,
                "mean": 0.007104,
                "median": 0.007100,
                "min": 0.001216,
                "sse": 0.007050,
                "std": 0.003046,
            },
        },
        id="fr2_desk",
    ),
]


@pytest.mark.parametrize(("gt_name", "est_name", "expected"), REFERENCE_ROWS)
def test_reference_numbers(
    trajectory_dir: Path, gt_name: str, est_name: str, expected: dict[str, Any]
) -> None:
    gt = read_tum(trajectory_dir / gt_name, duplicate_timestamps="first")
    est = read_tum(trajectory_dir / est_name, duplicate_timestamps="first")
    sim3 = ate(gt, est, align_method="sim3")
    se3 = ate(gt, est, align_method="se3")
    paper = ate(gt, est, align_method="paper")
    for result in (sim3, se3, paper):
        assert result.pairs == expected["pairs"]
    assert round(sim3.alignment.scale, 10) == expected["sim3_scale"]
    assert round(paper.alignment.scale, 10) == expected["paper_scale"]
    assert se3.alignment.scale == 1.0
    assert sim3.rmse == pytest.approx(expected["sim3_rmse"], abs=1e-6)
    assert se3.rmse == pytest.approx(expected["se3_rmse"], abs=1e-6)
    assert paper.rmse == pytest.approx(expected["paper_rmse"], abs=1e-6)
    assert round(sim3.rmse, 6) == expected["sim3_rmse"]
    assert round(se3.rmse, 6) == expected["se3_rmse"]
    assert round(paper.rmse, 6) == expected["paper_rmse"]
    for name, value in expected["sim3_stats"].items():
        assert round(getattr(sim3.stats, name), 6) == value, name
    assert paper.rmse >= sim3.rmse
    assert sim3.completeness == pytest.approx(expected["pairs"] / len(gt))


def _to_evo(traj: Trajectory) -> Any:
    trajectory = pytest.importorskip("evo.core.trajectory")
    return trajectory.PoseTrajectory3D(
        positions_xyz=traj.positions,
        orientations_quat_wxyz=np.roll(traj.quaternions_xyzw, 1, axis=1),
        timestamps=traj.timestamps_secs,
    )


def _evo_stats(metric: Any) -> dict[str, float]:
    return {k: float(v) for k, v in metric.get_all_statistics().items()}


def _assert_stats_close(ours: Any, theirs: dict[str, float], tol: float = 1e-9) -> None:
    for name in ("rmse", "mean", "median", "std", "min", "max", "sse"):
        assert getattr(ours, name) == pytest.approx(theirs[name], rel=tol, abs=tol), name


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("method", ["sim3", "se3", "none"])
def test_ate_matches_evo(seed: int, method: AlignMethod, pair_factory: Callable[..., Any]) -> None:
    sync = pytest.importorskip("evo.core.sync")
    metrics = pytest.importorskip("evo.core.metrics")
    pair = pair_factory(seed, noise=0.01 * (seed + 1), scale=0.2 + seed)
    ref, est = sync.associate_trajectories(_to_evo(pair.gt), _to_evo(pair.est), max_diff=0.01)
    scale = 1.0
    if method != "none":
        _, _, scale = est.align(ref, correct_scale=method == "sim3")
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))

    ours = ate(pair.gt, pair.est, align_method=method)
    assert ours.pairs == ref.num_poses
    assert ours.alignment.scale == pytest.approx(scale, rel=1e-9)
    _assert_stats_close(ours.stats, _evo_stats(ape))
    np.testing.assert_allclose(ours.est_positions, est.positions_xyz, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(
    ("delta", "all_pairs", "method"),
    [(1, False, "none"), (4, False, "none"), (3, True, "none"), (2, False, "sim3")],
)
def test_rpe_matches_evo(
    seed: int, delta: int, all_pairs: bool, method: AlignMethod, pair_factory: Callable[..., Any]
) -> None:
    sync = pytest.importorskip("evo.core.sync")
    metrics = pytest.importorskip("evo.core.metrics")
    units = pytest.importorskip("evo.core.units")
    pair = pair_factory(seed + 10)
    ref, est = sync.associate_trajectories(_to_evo(pair.gt), _to_evo(pair.est), max_diff=0.01)
    if method == "sim3":
        est.align(ref, correct_scale=True)
    evo_stats = {}
    for relation in ("translation_part", "rotation_angle_deg"):
        metric = metrics.RPE(
            getattr(metrics.PoseRelation, relation),
            delta=delta,
            delta_unit=units.Unit.frames,
            all_pairs=all_pairs,
        )
        metric.process_data((ref, est))
        evo_stats[relation] = _evo_stats(metric)
        n_pairs = len(metric.error)

    ours = rpe(pair.gt, pair.est, delta_frames=delta, all_pairs=all_pairs, align_method=method)
    assert ours.rpe_pairs == n_pairs
    assert ours.pairs == ref.num_poses
    _assert_stats_close(ours.trans, evo_stats["translation_part"])
    _assert_stats_close(ours.rot_deg, evo_stats["rotation_angle_deg"])


def test_rpe_on_reference_matches_evo(trajectory_dir: Path) -> None:
    sync = pytest.importorskip("evo.core.sync")
    metrics = pytest.importorskip("evo.core.metrics")
    gt = read_tum(trajectory_dir / "freiburg1_xyz-groundtruth.txt", duplicate_timestamps="first")
    est = read_tum(trajectory_dir / "freiburg1_xyz-ORB_kf_mono.txt", duplicate_timestamps="first")
    ref_e, est_e = sync.associate_trajectories(_to_evo(gt), _to_evo(est))
    est_e.align(ref_e, correct_scale=True)
    trans = metrics.RPE(metrics.PoseRelation.translation_part)
    trans.process_data((ref_e, est_e))
    rot = metrics.RPE(metrics.PoseRelation.rotation_angle_deg)
    rot.process_data((ref_e, est_e))
    ours = rpe(gt, est, align_method="sim3")
    _assert_stats_close(ours.trans, _evo_stats(trans))
    _assert_stats_close(ours.rot_deg, _evo_stats(rot))


def test_rpe_rejects_bad_delta(pair_factory: Callable[..., Any]) -> None:
    pair = pair_factory(0)
    with pytest.raises(ValueError, match="delta_frames must be >= 1"):
        rpe(pair.gt, pair.est, delta_frames=0)
    with pytest.raises(ValueError, match="leaves no pair"):
        rpe(pair.gt, pair.est, delta_frames=100_000)


def test_ate_errors_are_never_silent(pair_factory: Callable[..., Any]) -> None:
    pair = pair_factory(1)
    shifted = Trajectory(
        pair.est.timestamps_secs + 1e4, pair.est.positions, pair.est.quaternions_xyzw
    )
    with pytest.raises(AssociationError):
        ate(pair.gt, shifted)
    with pytest.raises(AlignmentError, match="got 2"):
        ate(pair.gt, pair.est.select(np.array([0, 1])))


def test_error_stats_rejects_empty() -> None:
    with pytest.raises(ValueError, match="no errors"):
        error_stats(np.array([]))


def test_failure_rule_and_ranking() -> None:
    good = SimpleNamespace(name="good", rmse=0.02, completeness=1.0)
    better = SimpleNamespace(name="better", rmse=0.01, completeness=0.95)
    edge = SimpleNamespace(name="edge", rmse=0.03, completeness=0.9)
    lost = SimpleNamespace(name="lost", rmse=0.001, completeness=0.5)
    lost_less = SimpleNamespace(name="lost_less", rmse=0.5, completeness=0.8)
    exploded = SimpleNamespace(name="exploded", rmse=float("nan"), completeness=1.0)
    runs = [lost, exploded, good, lost_less, edge, better]
    ranked = [run.name for run in sorted(runs, key=ranking_key)]
    assert ranked == ["better", "good", "edge", "exploded", "lost_less", "lost"]
    assert not is_failed(0.03, 0.9)
    assert is_failed(0.03, 0.8999)
    assert is_failed(float("inf"), 1.0)
    relaxed = sorted(runs[:1] + runs[2:3], key=lambda r: ranking_key(r, min_completeness=0.0))
    assert [run.name for run in relaxed] == ["lost", "good"]


def _random_sim3(rng: np.random.Generator, scale: float) -> tuple[np.ndarray, np.ndarray, float]:
    q = rng.normal(size=(1, 4))
    rotation = rotation_matrices_from_quaternions_xyzw(q / np.linalg.norm(q))[0]
    return rotation, rng.normal(size=3), scale


def _write_groundtruth_sync(
    path: Path, stamps: np.ndarray, positions: np.ndarray, valid: np.ndarray
) -> None:
    lines = []
    for stamp, position, ok in zip(stamps, positions, valid, strict=True):
        pose = " ".join(f"{v:.12f}" for v in position) + " 0 0 0 1" if ok else " ".join(["NaN"] * 7)
        lines.append(f"{stamp:.6f} {pose}")
    path.write_text("\n".join(lines) + "\n")


def test_monovo_drift_recovers_injected_drift(tmp_path: Path, rng: np.random.Generator) -> None:
    n_rows = 401  # odd: floor(n/2) and ceil(n/2) differ
    stamps = 1000.0 + np.arange(n_rows) * 0.05
    angle = np.linspace(0.0, 2.0 * np.pi, n_rows)
    truth = np.column_stack((3.0 * np.cos(angle), 2.0 * np.sin(angle), 0.3 * np.sin(3 * angle)))
    valid = np.zeros(n_rows, dtype=bool)
    valid[:90] = True
    valid[-90:] = True
    path = tmp_path / "groundtruthSync.txt"
    _write_groundtruth_sync(path, stamps, truth, valid)
    gt = read_groundtruth_sync(path)

    r_a, t_a, s_a = _random_sim3(rng, 0.5)  # gt_from_est for the first half
    r_e, t_e, s_e = _random_sim3(rng, 0.4)  # gt_from_est for the second half
    half = n_rows // 2
    est_positions = np.empty_like(truth)
    est_positions[:half] = (truth[:half] - t_a) @ r_a / s_a
    est_positions[half:] = (truth[half:] - t_e) @ r_e / s_e
    frames = np.arange(0, n_rows, 2)  # every other image, shuffled, stamps off by 0.4 ms
    order = rng.permutation(len(frames))
    est = Trajectory(
        stamps[frames][order] + 0.0004,
        est_positions[frames][order],
        quaternions_xyzw_from_rotation_matrices(np.tile(np.eye(3), (len(frames), 1, 1))),
    )

    result = monovo_drift(gt, est)
    assert result.e_s == pytest.approx(s_a / s_e, rel=1e-9)
    cos_angle = (np.trace(r_e @ r_a.T) - 1.0) / 2.0
    assert result.e_r_deg == pytest.approx(np.degrees(np.arccos(cos_angle)), abs=1e-7)
    assert result.rmse_start == pytest.approx(0.0, abs=1e-9)
    assert result.rmse_end == pytest.approx(0.0, abs=1e-9)
    p = est_positions[frames]
    expected_align = np.sqrt(
        np.mean(np.sum(((s_e * p @ r_e.T + t_e) - (s_a * p @ r_a.T + t_a)) ** 2, axis=1))
    )
    assert result.e_align == pytest.approx(expected_align, rel=1e-9)
    assert result.e_rmse > 0.0
    assert result.frames == len(frames)
    assert result.frames_start == 45
    # The last frame's stamp is 0.4 ms after the last GT row, outside the end span (as Matlab).
    assert result.frames_end == 44
    assert result.completeness == pytest.approx(90 / 180)
    s_drift = result.drift_transform[:3, :3]
    np.testing.assert_allclose(s_drift, (s_e / s_a) * r_e @ r_a.T, atol=1e-9)


def test_monovo_drift_without_drift_is_zero(tmp_path: Path) -> None:
    n_rows = 200
    stamps = np.arange(n_rows) * 0.05
    angle = np.linspace(0.0, 2.0 * np.pi, n_rows)
    truth = np.column_stack((np.cos(angle), np.sin(angle), 0.2 * np.cos(2 * angle)))
    valid = np.ones(n_rows, dtype=bool)
    valid[30:170] = False
    path = tmp_path / "groundtruthSync.txt"
    _write_groundtruth_sync(path, stamps, truth, valid)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (n_rows, 1))
    result = monovo_drift(read_groundtruth_sync(path), Trajectory(stamps, 0.1 * truth, quats))
    assert result.e_align == pytest.approx(0.0, abs=1e-9)
    assert result.e_r_deg == pytest.approx(0.0, abs=1e-6)
    assert result.e_s == pytest.approx(1.0, rel=1e-9)
    assert result.e_rmse == pytest.approx(0.0, abs=1e-9)
    assert result.rmse == result.e_rmse
    assert result.completeness == 1.0


def test_monovo_drift_errors(tmp_path: Path) -> None:
    n_rows = 100
    stamps = np.arange(n_rows) * 0.05
    truth = np.column_stack((np.cos(stamps), np.sin(stamps), stamps))
    valid = np.ones(n_rows, dtype=bool)
    path = tmp_path / "groundtruthSync.txt"
    _write_groundtruth_sync(path, stamps, truth, valid)
    gt = read_groundtruth_sync(path)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (n_rows, 1))
    with pytest.raises(AssociationError, match=r"within 0\.001 s"):
        monovo_drift(gt, Trajectory(stamps + 0.002, truth, quats))
    only_start = np.arange(40)
    with pytest.raises(AlignmentError, match=r"end segment .* has 0 estimated frames"):
        monovo_drift(gt, Trajectory(stamps[only_start], truth[only_start], quats[only_start]))
