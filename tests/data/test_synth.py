"""The renderer's ground truth is exact, and output is deterministic per seed."""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from srvo._srvo import Camera, Renderer
from srvo.data.camera_path import PanPath, path_for_scene
from srvo.data.scene import SCENES, build_scene
from srvo.data.sequence import Sequence
from srvo.data.synth import SynthConfig, synthesize


def warp_error(
    camera: Camera,
    image_a: np.ndarray,
    depth_a: np.ndarray,
    pose_a: np.ndarray,
    image_b: np.ndarray,
    depth_b: np.ndarray,
    pose_b: np.ndarray,
) -> tuple[np.ndarray, float]:
    """Photometric error of B's pixels warped into A with the true depth and poses, on pixels that
    A sees unoccluded and away from depth edges; returns the errors and the fraction kept."""
    h, w = depth_b.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    z = depth_b.astype(np.float64)
    points_b = np.stack(
        [(u - camera.cx) / camera.fx * z, (v - camera.cy) / camera.fy * z, z], axis=-1
    )
    a_from_b = np.linalg.inv(pose_a) @ pose_b
    points_a = points_b @ a_from_b[:3, :3].T + a_from_b[:3, 3]
    ua = camera.fx * points_a[..., 0] / points_a[..., 2] + camera.cx
    va = camera.fy * points_a[..., 1] / points_a[..., 2] + camera.cy
    map_x, map_y = ua.astype(np.float32), va.astype(np.float32)
    sampled = cv2.remap(
        image_a.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR, borderValue=np.nan
    )
    sampled_depth = cv2.remap(
        depth_a.astype(np.float32), map_x, map_y, cv2.INTER_NEAREST, borderValue=np.nan
    )
    # Away from depth discontinuities and creases in B (silhouettes are anti-aliased mixtures):
    # inverse depth is affine in (u, v) on a plane, so its Laplacian vanishes there.
    inv = 1.0 / z
    crease = np.abs(cv2.Laplacian(inv, cv2.CV_64F)) > 1e-3 * inv
    smooth = cv2.erode((~crease).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    # ... and where A sees the same surface (not occluded), inside A's image.
    visible = np.abs(sampled_depth - points_a[..., 2]) < 0.01 * points_a[..., 2]
    inside = (ua > 1) & (ua < w - 2) & (va > 1) & (va < h - 2)
    keep = smooth & visible & inside & np.isfinite(sampled)
    return np.abs(sampled[keep] - image_b[keep]), float(keep.mean())


@pytest.mark.parametrize("scene_name", SCENES)
def test_warping_with_true_pose_and_depth_is_photo_consistent(scene_name: str) -> None:
    spec = build_scene(scene_name, 5)
    path = path_for_scene(spec, 5)
    camera = Camera(320, 240, 192.0, 192.0, 159.5, 119.5)
    renderer, scene = Renderer(camera), spec.compile()
    pose_a, pose_b = path.world_from_camera(1.0), path.world_from_camera(1.1)
    image_a, depth_a = renderer.render(scene, pose_a)
    image_b, depth_b = renderer.render(scene, pose_b)
    assert np.linalg.norm(pose_a[:3, 3] - pose_b[:3, 3]) > 0.04  # real motion between the frames
    errors, kept = warp_error(camera, image_a, depth_a, pose_a, image_b, depth_b, pose_b)
    assert kept > 0.5
    # Radiance is in [0, 1]: a median error of 0.004 is about one 8-bit grey level.
    assert float(np.median(errors)) < 0.004
    assert float(np.percentile(errors, 95)) < 0.03
    # A wrong pose is clearly worse, so the check has teeth.
    shifted = pose_b.copy()
    shifted[:3, 3] += 0.02
    worse, _ = warp_error(camera, image_a, depth_a, pose_a, image_b, depth_b, shifted)
    assert float(np.median(worse)) > 3 * float(np.median(errors))


def test_written_sequence_is_exact_ground_truth(room_sequence: Path) -> None:
    seq = Sequence(room_sequence)
    gt = seq.groundtruth
    assert gt is not None and len(gt) == len(seq) == 8
    poses = np.tile(np.eye(4), (len(gt), 1, 1))
    poses[:, :3, :3] = gt.rotations()
    poses[:, :3, 3] = gt.positions
    cam = seq.calibration.camera
    a, b = 0, 5
    depth_a, depth_b = seq.depth(a), seq.depth(b)
    assert depth_a is not None and depth_b is not None
    errors, kept = warp_error(cam, seq.frame(a), depth_a, poses[a], seq.frame(b), depth_b, poses[b])
    assert kept > 0.5
    assert float(np.median(errors)) < 1.5  # 8-bit grey levels
    assert float(np.percentile(errors, 90)) < 8.0


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(folder).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    config = SynthConfig(
        frames=3, width=96, height=72, scene="corridor", seed=9, vignette=0.1, exposure_stops=0.3
    )
    synthesize(tmp_path / "a", config)
    synthesize(tmp_path / "b", config)
    synthesize(
        tmp_path / "c", SynthConfig(frames=3, width=96, height=72, scene="corridor", seed=10)
    )
    assert _digest(tmp_path / "a") == _digest(tmp_path / "b")
    assert _digest(tmp_path / "a") != _digest(tmp_path / "c")


def test_any_size_including_tum_and_paper_sizes(tmp_path: Path) -> None:
    for w, h in ((1280, 1024), (704, 528), (37, 23)):
        summary = synthesize(tmp_path / f"s{w}", SynthConfig(frames=1, width=w, height=h))
        assert Sequence(summary.path).frame(0).shape == (h, w)


def test_effects_are_recorded(fov_sequence: Path) -> None:
    seq = Sequence(fov_sequence)
    assert seq.calibration.camera.distortion == "fov"
    assert seq.photometric.vignette is not None and seq.photometric.inverse_response is not None
    exposures = seq.exposures_ms
    assert exposures is not None and np.ptp(exposures) > 0
    rectified = seq.rectified(0)
    assert rectified.shape == (128, 160)
    assert (Path(fov_sequence) / "synth.json").exists()


def test_motion_blur_smooths_the_frame(tmp_path: Path) -> None:
    sharp = synthesize(
        tmp_path / "sharp", SynthConfig(frames=2, width=160, height=120, speed_mps=3.0)
    )
    blurred = synthesize(
        tmp_path / "blur",
        SynthConfig(frames=2, width=160, height=120, speed_mps=3.0, blur_samples=5, exposure_ms=30),
    )

    def sharpness(p: Path) -> float:
        f = Sequence(p).frame(1).astype(np.float64)
        return float(np.abs(np.diff(f, axis=1)).mean())

    assert sharpness(blurred.path) < 0.95 * sharpness(sharp.path)


def test_supersampled_frames_average_a_finer_render(tmp_path: Path) -> None:
    base = {"frames": 2, "scene": "room", "seed": 4}
    coarse = synthesize(tmp_path / "one", SynthConfig(width=80, height=60, **base))
    fine = synthesize(tmp_path / "fine", SynthConfig(width=160, height=120, **base))
    ss = synthesize(tmp_path / "ss", SynthConfig(width=80, height=60, supersample=2, **base))
    one, fine_seq, ss_seq = Sequence(coarse.path), Sequence(fine.path), Sequence(ss.path)
    for i in range(2):
        # Each pixel is the mean of the 2x2 block of the 2x render (8-bit rounding apart) ...
        blocks = fine_seq.frame(i).astype(np.float64).reshape(60, 2, 80, 2).mean(axis=(1, 3))
        assert np.abs(ss_seq.frame(i).astype(np.float64) - blocks).max() <= 2.0
        # ... which is not the one-sample render, while depth and poses are exactly its.
        assert np.abs(ss_seq.frame(i).astype(np.int16) - one.frame(i)).max() > 10
        np.testing.assert_array_equal(ss_seq.depth(i), one.depth(i))
    assert ss_seq.calibration.camera == one.calibration.camera
    np.testing.assert_array_equal(ss_seq.groundtruth.positions, one.groundtruth.positions)
    assert '"supersample": 2' in (ss.path / "synth.json").read_text()
    assert "supersample" not in (coarse.path / "synth.json").read_text()


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"frames": 0}, "frames must be"),
        ({"scene": "moon"}, "unknown scene"),
        ({"lens": "fisheye"}, "unknown lens"),
        ({"exposure_ms": 50.0}, "does not fit"),
        ({"vignette": 1.5}, "vignette must be"),
        ({"width": 8}, "at least 16x16"),
        ({"supersample": 0}, "supersample must be"),
        ({"supersample": 9}, "supersample must be"),
    ],
)
def test_bad_settings(tmp_path: Path, kwargs: dict[str, object], fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        synthesize(tmp_path / "x", SynthConfig(**kwargs))  # type: ignore[arg-type]


def test_pan_path_turns_at_its_peak_rate_after_the_start(tmp_path: Path) -> None:
    spec = build_scene("room", 1)
    base = path_for_scene(spec, 1)
    pan = PanPath(base, peak_rate_rad_per_s=np.pi, period_secs=4.0, start_secs=1.0)
    times = np.arange(150) / 30.0
    poses, plain = pan.poses(times), base.poses(times)
    np.testing.assert_array_equal(poses[:, :3, 3], plain[:, :3, 3])  # the same positions
    np.testing.assert_array_equal(poses[:31], plain[:31])  # no pan before start_secs
    # Turn of the camera between consecutive frames, on top of the base path's own turn.
    relative = np.einsum("nji,njk->nik", poses[:-1, :3, :3], poses[1:, :3, :3])
    base_rel = np.einsum("nji,njk->nik", plain[:-1, :3, :3], plain[1:, :3, :3])

    def angle_deg(r: np.ndarray) -> np.ndarray:
        cos = np.clip((np.trace(r, axis1=1, axis2=2) - 1) / 2, -1, 1)
        return np.degrees(np.arccos(cos))

    assert angle_deg(relative).max() > 6.0  # the pan peaks at 6 degrees per frame
    assert angle_deg(relative).max() < 6.0 + angle_deg(base_rel).max() + 1e-6
    assert pan.pan_rad(1.0 + 2.0) == pytest.approx(4.0)  # out to 2 ω_max / ω at half a period
    summary = synthesize(
        tmp_path / "pan", SynthConfig(frames=3, width=64, height=48), camera_path=pan
    )
    assert summary.frames == 3
    assert '"camera_path"' in (tmp_path / "pan" / "synth.json").read_text()
    with pytest.raises(ValueError, match="period_secs"):
        PanPath(base, 1.0, period_secs=0.0)


def test_distant_texture_moves_with_the_geometry() -> None:
    """Far, minified texture must move as its depth and the poses say, to a hundredth of a
    pixel. A photo of odd size (the 191-row `page`) once had mip levels whose wrap period
    differed from level 0's, so on the open scene's 60 m backdrop (many repetitions in) the
    coarse levels showed other content and trilinear blending shifted it between frames:
    0.048 px along the epipolar lines of this pair (the 4 frames 207 -> 211 of open s1), which
    biased far points' depths by 5-10 % with the true poses (vo_rotation.md)."""
    spec = build_scene("open", 1)
    path = path_for_scene(spec, 1)
    camera = Camera(640, 480, 384.0, 384.0, 319.5, 239.5)
    renderer, scene = Renderer(camera), spec.compile()
    pose_a, pose_b = path.world_from_camera(6.9), path.world_from_camera(6.9 + 4 / 30)
    image_a, depth_a = renderer.render(scene, pose_a)
    image_b, depth_b = renderer.render(scene, pose_b)
    h, w = depth_b.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    z = depth_b.astype(np.float64)
    a_from_b = np.linalg.inv(pose_a) @ pose_b

    def project(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = np.stack(
            [(u - camera.cx) / camera.fx * depth, (v - camera.cy) / camera.fy * depth, depth], -1
        )
        q = p @ a_from_b[:3, :3].T + a_from_b[:3, 3]
        return (
            camera.fx * q[..., 0] / q[..., 2] + camera.cx,
            camera.fy * q[..., 1] / q[..., 2] + camera.cy,
            q[..., 2],
        )

    ua, va, za = project(z)
    un, vn, _ = project(0.5 * z)  # the epipolar direction, toward nearer
    du, dv = un - ua, vn - va
    norm = np.hypot(du, dv)
    image = image_a.astype(np.float32)
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3) / 8
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3) / 8
    mx, my = ua.astype(np.float32), va.astype(np.float32)

    def at(a: np.ndarray, mode: int = cv2.INTER_CUBIC) -> np.ndarray:
        return cv2.remap(a.astype(np.float32), mx, my, mode, borderValue=np.nan)

    sampled = at(image)
    along = (at(gx) * du + at(gy) * dv) / np.maximum(norm, 1e-12)
    inv = 1.0 / z
    crease = np.abs(cv2.Laplacian(inv, cv2.CV_64F)) > 1e-3 * inv
    smooth = cv2.erode((~crease).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    visible = np.abs(at(depth_a, cv2.INTER_NEAREST) - za) < 0.01 * za
    inside = (ua > 3) & (ua < w - 4) & (va > 3) & (va < h - 4)
    usable = smooth & visible & inside & np.isfinite(sampled) & np.isfinite(along)

    def shift(mask: np.ndarray) -> float:
        """Least-squares common shift along the epipolar lines (one Gauss-Newton step)."""
        r, g = (image_b - sampled)[mask], along[mask]
        return float(np.sum(r * g) / np.sum(g * g))

    far = usable & (z > 20.0)
    assert far.sum() > 20000  # the backdrop fills a good part of this view
    assert abs(shift(far)) < 0.015
    assert abs(shift(usable & (z < 10.0))) < 0.015
