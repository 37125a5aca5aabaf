"""The tracking front end from Python: pyramids, pixel selection and the coarse tracker."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from numpy.typing import NDArray

from srvo import _srvo

W, H = 640, 480


def camera() -> _srvo.Camera:
    return _srvo.Camera(W, H, 500.0, 500.0, 319.5, 239.5)


def texture(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    return (
        128.0
        + 50.0 * np.sin(x * 23.0) * np.cos(y * 19.0)
        + 30.0 * np.sin(x * 7.0 + y * 11.0)
        + 20.0 * np.cos(x * 61.0 - y * 47.0)
    )


def rotation(axis_angle: tuple[float, float, float]) -> NDArray[np.float64]:
    w = np.asarray(axis_angle, dtype=np.float64)
    theta = float(np.linalg.norm(w))
    if theta < 1e-12:
        return np.eye(3)
    k = w / theta
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(theta) * kx + (1.0 - np.cos(theta)) * kx @ kx


def plane_image(target_from_reference: NDArray[np.float64]) -> NDArray[np.float32]:
    """A textured plane z = 1 (reference frame) seen by the target camera."""
    reference_from_target = np.linalg.inv(target_from_reference)
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - 319.5) / 500.0, (v - 239.5) / 500.0, np.ones_like(u)], axis=-1)
    d = rays @ reference_from_target[:3, :3].T
    o = reference_from_target[:3, 3]
    t = (1.0 - o[2]) / d[..., 2]
    p = o + d * t[..., None]
    return texture(p[..., 0], p[..., 1]).astype(np.float32)


def motion() -> NDArray[np.float64]:
    m = np.eye(4)
    m[:3, :3] = rotation((0.01, -0.008, 0.005))
    m[:3, 3] = (0.02, -0.01, 0.015)
    return m


@pytest.fixture(scope="module")
def frames() -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]]:
    truth = motion()
    return plane_image(np.eye(4)), plane_image(truth), truth


def test_pyramid_levels_follow_dso_and_are_not_copied(
    frames: tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]],
) -> None:
    levels = _srvo.build_pyramid(frames[0], camera())
    assert [lv.shape for lv in levels] == [
        (480, 640, 4),
        (240, 320, 4),
        (120, 160, 4),
        (60, 80, 4),
        (30, 40, 4),  # halved down to 2400 px (DSO's 5000 stops at 80x60)
    ]
    for lv in levels:
        assert lv.dtype == np.float32
        assert lv.flags.c_contiguous
        # The Rust buffer was handed over: numpy did not allocate (and fill) its own copy.
        assert not lv.flags.owndata
        base = lv
        while isinstance(base, np.ndarray):
            assert not base.flags.owndata
            base = base.base
        assert base is not None
        assert np.shares_memory(lv[..., 0], lv)
    level0 = levels[0]
    np.testing.assert_allclose(level0[..., 0], frames[0], atol=1e-4)
    gx = 0.5 * (frames[0][10, 12] - frames[0][10, 10])
    assert level0[10, 11, 1] == pytest.approx(gx, abs=1e-4)
    np.testing.assert_allclose(
        level0[..., 3], level0[..., 1] ** 2 + level0[..., 2] ** 2, rtol=1e-5, atol=1e-4
    )


def test_uint8_images_are_accepted() -> None:
    img = np.random.default_rng(0).integers(0, 256, size=(H, W), dtype=np.uint8)
    levels = _srvo.build_pyramid(img, camera())
    np.testing.assert_array_equal(levels[0][..., 0], img.astype(np.float32))


def test_select_pixels_is_deterministic_and_reaches_the_target(
    frames: tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]],
) -> None:
    points, factors = _srvo.select_pixels(frames[0], camera())
    again, _ = _srvo.select_pixels(frames[0], camera())
    assert points.shape == (2000, 2)
    assert points.dtype == np.float64
    assert factors.shape == (2000,)
    assert factors.dtype == np.uint8
    assert set(np.unique(factors)) <= {1, 2, 4}
    np.testing.assert_array_equal(points, again)
    assert (points[:, 0] >= 4).all() and (points[:, 0] < W - 4).all()
    fewer, _ = _srvo.select_pixels(frames[0], camera(), target_points=500)
    assert fewer.shape == (500, 2)


def test_tracker_recovers_the_motion(
    frames: tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]],
) -> None:
    reference, target, truth = frames
    points, _ = _srvo.select_pixels(reference, camera())
    tracker = _srvo.Tracker(camera())
    result = tracker.track(reference, points, np.ones(len(points)), target)
    assert result.is_good
    assert result.quality == "good"
    estimate = result.target_from_reference
    assert estimate.shape == (4, 4)
    assert np.linalg.norm(estimate[:3, 3] - truth[:3, 3]) < 1e-3
    cos = (np.trace(estimate[:3, :3].T @ truth[:3, :3]) - 1.0) / 2.0
    assert np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) < 0.05
    assert len(result.rmse_per_level) == 5
    assert result.flow_rotation_translation_px > 1.0
    assert result.keyframe_score() > 0.0
    assert "good" in repr(result)


def test_tracking_from_threads_matches(
    frames: tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]],
) -> None:
    reference, target, _ = frames
    points, _ = _srvo.select_pixels(reference, camera(), target_points=800)
    tracker = _srvo.Tracker(camera())
    depths = np.ones(len(points))
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(
            pool.map(lambda _: tracker.track(reference, points, depths, target), range(4))
        )
    for r in results[1:]:
        np.testing.assert_array_equal(r.target_from_reference, results[0].target_from_reference)


def test_hypotheses_and_initial_guesses(
    frames: tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]],
) -> None:
    reference, target, truth = frames
    points, _ = _srvo.select_pixels(reference, camera(), target_points=800)
    tracker = _srvo.Tracker(camera())
    hyps = _srvo.motion_hypotheses(np.eye(4), np.eye(4))
    assert len(hyps) == 31
    r = tracker.track(reference, points, np.ones(len(points)), target, hypotheses=hyps[:3])
    assert r.is_good and 1 <= r.hypotheses_tried <= 3
    r = tracker.track(reference, points, np.ones(len(points)), target, initial=truth)
    assert np.linalg.norm(r.target_from_reference[:3, 3] - truth[:3, 3]) < 1e-3


def test_bad_inputs_raise_clear_errors(
    frames: tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float64]],
) -> None:
    reference, target, _ = frames
    points, _ = _srvo.select_pixels(reference, camera(), target_points=300)
    depths = np.ones(len(points))
    tracker = _srvo.Tracker(camera())
    with pytest.raises(ValueError, match=r"expected shape \(480, 640\)"):
        _srvo.build_pyramid(reference[:240], camera())
    with pytest.raises(ValueError, match="uint8 or float32"):
        _srvo.build_pyramid(reference.astype(np.float64), camera())
    with pytest.raises(ValueError, match="C-contiguous"):
        _srvo.build_pyramid(np.asfortranarray(reference), camera())
    small = _srvo.Camera(100, 50, 80.0, 80.0, 49.5, 24.5)
    with pytest.raises(ValueError, match="pyramid levels"):
        _srvo.build_pyramid(np.zeros((50, 100), np.float32), small)
    with pytest.raises(_srvo.SrvoError, match="not enough texture"):
        _srvo.select_pixels(np.full((H, W), 80, np.uint8), camera())
    with pytest.raises(_srvo.SrvoError, match="not enough texture"):
        tracker.track(reference, points, depths, np.zeros((H, W), np.float32))
    bad = depths.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match=r"inverse_depths\[3\]"):
        tracker.track(reference, points, bad, target)
    with pytest.raises(ValueError, match="one per point"):
        tracker.track(reference, points, depths[:-1], target)
    nan_image = reference.copy()
    nan_image[5, 5] = np.nan
    with pytest.raises(ValueError, match=r"NaN|finite"):
        tracker.track(nan_image, points, depths, target)
    with pytest.raises(ValueError, match="rigid"):
        tracker.track(reference, points, depths, target, initial=np.zeros((4, 4)))
    with pytest.raises(ValueError, match="pinhole"):
        _srvo.Tracker(
            _srvo.Camera(W, H, 500.0, 500.0, 319.5, 239.5, distortion="fov", params=[0.9])
        )
    assert issubclass(_srvo.SrvoError, Exception)
    assert not issubclass(_srvo.SrvoError, ValueError)
