"""Alignment methods: Umeyama Sim(3)/SE(3), the paper's Eq. 1-4, and degenerate inputs."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from srvo.eval import AlignmentError, AlignMethod, align
from srvo.eval.align import quaternions_xyzw_from_rotation_matrices
from srvo.eval.trajectory import rotation_matrices_from_quaternions_xyzw


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=(1, 4))
    rotation: np.ndarray = rotation_matrices_from_quaternions_xyzw(q / np.linalg.norm(q))[0]
    return rotation


@pytest.mark.parametrize("method", ["sim3", "paper"])
def test_recovers_an_exact_similarity(rng: np.random.Generator, method: AlignMethod) -> None:
    est = rng.normal(size=(50, 3))
    rotation = _random_rotation(rng)
    gt = 2.5 * est @ rotation.T + np.array([1.0, -2.0, 3.0])
    result = align(gt, est, method)
    np.testing.assert_allclose(result.rotation, rotation, atol=1e-12)
    assert result.scale == pytest.approx(2.5, rel=1e-12)
    np.testing.assert_allclose(result.apply_to_positions(est), gt, atol=1e-12)


def test_se3_has_unit_scale_and_none_is_identity(rng: np.random.Generator) -> None:
    est = rng.normal(size=(20, 3))
    gt = 3.0 * est + 1.0
    se3 = align(gt, est, "se3")
    assert se3.scale == 1.0
    np.testing.assert_allclose(se3.rotation, np.eye(3), atol=1e-12)
    none = align(gt, est, "none")
    np.testing.assert_array_equal(none.apply_to_positions(est), est)


def test_paper_scale_is_the_ratio_of_centroid_distances(rng: np.random.Generator) -> None:
    est = rng.normal(size=(30, 3))
    gt = 1.7 * est + rng.normal(scale=0.3, size=(30, 3))
    result = align(gt, est, "paper")
    gt_c, est_c = gt - gt.mean(0), est - est.mean(0)
    expected = np.linalg.norm(gt_c, axis=1).sum() / np.linalg.norm(est_c, axis=1).sum()
    assert result.scale == pytest.approx(expected, rel=1e-14)
    np.testing.assert_allclose(result.rotation, align(gt, est, "sim3").rotation, atol=1e-15)
    sim3_rmse = np.sqrt(np.mean(np.sum((align(gt, est).apply_to_positions(est) - gt) ** 2, 1)))
    paper_rmse = np.sqrt(np.mean(np.sum((result.apply_to_positions(est) - gt) ** 2, 1)))
    assert paper_rmse >= sim3_rmse


def test_reflection_guard_returns_a_rotation(rng: np.random.Generator) -> None:
    est = rng.normal(size=(40, 3))
    gt = est * np.array([1.0, 1.0, -1.0])  # a mirror image: U V^T would be a reflection
    for method in ("sim3", "se3", "paper"):
        result = align(gt, est, method)
        assert np.linalg.det(result.rotation) == pytest.approx(1.0)


@pytest.mark.parametrize("method", ["sim3", "se3", "paper"])
def test_degenerate_inputs_raise(method: AlignMethod) -> None:
    two = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    with pytest.raises(AlignmentError, match="at least 3 matched poses, got 2"):
        align(two, two, method)
    line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
    with pytest.raises(AlignmentError, match="rank 1 < 2"):
        align(line, line * 2.0, method)
    same = np.ones((5, 3))
    with pytest.raises(AlignmentError, match="rank 0 < 2"):
        align(same, same, method)


def test_bad_arguments_raise() -> None:
    points = np.zeros((4, 3))
    unknown: Any = "umeyama"
    with pytest.raises(ValueError, match="unknown alignment method 'umeyama'"):
        align(points, points, unknown)
    with pytest.raises(ValueError, match=r"\(4, 3\) and \(3, 3\)"):
        align(points, points[:3], "sim3")


def test_quaternion_conversion_round_trips(rng: np.random.Generator) -> None:
    quats = rng.normal(size=(200, 4))
    quats[:4] = np.eye(4)  # exercise every branch
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    back = quaternions_xyzw_from_rotation_matrices(rotation_matrices_from_quaternions_xyzw(quats))
    signs = np.sign(np.sum(back * quats, axis=1, keepdims=True))
    np.testing.assert_allclose(back * signs, quats, atol=1e-12)
