"""TUM RGB-D, EuRoC MAV and KITTI odometry folders read back as their TUM monoVO original.

Each test renders a small TUM monoVO sequence with exact poses, writes it in another layout with
the poses converted into that layout's convention (EuRoC: body poses through ``T_BS``, ns
stamps, wxyz; KITTI: 3×4 rows; TUM RGB-D: colour frames, ``rgb.txt``) and checks that the reader
returns the same frames, timestamps, camera and camera-to-world trajectory, to 1e-9.
"""

from __future__ import annotations

import functools
import re
from decimal import Decimal
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from srvo._srvo import Camera, Renderer
from srvo.data import LAYOUTS, detect_layout, open_sequence
from srvo.data.camera_file import CameraCalibration, write_camera_file
from srvo.data.camera_path import CameraPath, path_for_scene
from srvo.data.layouts.tum_rgbd import published_calibration
from srvo.data.scene import build_scene
from srvo.data.sequence import Sequence, SequenceWriter
from srvo.errors import SequenceFormatError
from srvo.eval.trajectory import Trajectory, write_tum

EXACT = 1e-9
SIZE = (160, 120)
PINHOLE = CameraCalibration(Camera(160, 120, 96.0, 95.5, 79.25, 59.75), "none", 160, 120)
# Stamps as the datasets write them.
RGBD_STAMPS = [f"1305031102.{175304 + 33_331 * k:06d}" for k in range(4)]
EUROC_NS = [1403636579763555584 + 50_000_000 * k for k in range(4)]
KITTI_STAMPS = [f"{0.103683 * k:.6e}" for k in range(4)]


def _seconds_from_ns(ns: int) -> float:
    return float(Decimal(ns) / Decimal(10**9))


@functools.cache
def _scene(seed: int) -> tuple[CameraPath, Any]:
    spec = build_scene("room", seed)
    return path_for_scene(spec, seed), spec.compile()


def render_original(
    out: Path, calibration: CameraCalibration, stamps: list[float], *, seed: int = 3
) -> Sequence:
    """A TUM monoVO sequence rendered through ``calibration``'s camera with exact poses."""
    path, scene = _scene(seed)
    renderer = Renderer(calibration.camera)
    with SequenceWriter(out, calibration) as writer:
        for k, t in enumerate(stamps):
            pose = path.world_from_camera(0.1 * k)
            radiance, _ = renderer.render(scene, pose)
            image = np.clip(np.rint(radiance * 300.0), 0, 255).astype(np.uint8)
            writer.add(image, t, world_from_camera=pose)
    return Sequence(out)


def poses(traj: Trajectory) -> NDArray[np.float64]:
    m = np.tile(np.eye(4), (len(traj), 1, 1))
    m[:, :3, :3] = traj.rotations()
    m[:, :3, 3] = traj.positions
    return m


def assert_same(seq: Sequence, original: Sequence) -> None:
    assert len(seq) == len(original)
    for i in range(len(seq)):
        np.testing.assert_array_equal(seq.frame(i), original.frame(i))
    assert np.abs(seq.timestamps_secs - original.timestamps_secs).max() <= EXACT
    assert seq.calibration == original.calibration
    gt, ref = seq.groundtruth, original.groundtruth
    assert gt is not None and ref is not None and len(gt) == len(ref)
    assert np.abs(gt.timestamps_secs - ref.timestamps_secs).max() <= EXACT
    assert np.abs(poses(gt) - poses(ref)).max() <= EXACT


# ---------------------------------------------------------------------------------------------
# Writers: the original in each layout's own convention.


def write_tum_rgbd(
    original: Sequence, root: Path, *, bag: str | None = "rgbd_dataset_freiburg1_xyz.bag"
) -> Path:
    (root / "rgb").mkdir(parents=True)
    lines = ["# color images"]
    if bag is not None:
        lines.append(f"# file: '{bag}'")
    lines.append("# timestamp filename")
    for i, stamp in enumerate(RGBD_STAMPS[: len(original)]):
        grey = original.frame(i)
        cv2.imwrite(str(root / "rgb" / f"{stamp}.png"), cv2.merge([grey, grey, grey]))
        lines.append(f"{stamp} rgb/{stamp}.png")
    (root / "rgb.txt").write_text("\n".join(lines) + "\n")
    assert original.groundtruth is not None
    write_tum(root / "groundtruth.txt", original.groundtruth)
    return root


def rigid(rotvec: list[float], t: list[float]) -> NDArray[np.float64]:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    m[:3, 3] = t
    return m


BODY_FROM_CAMERA = rigid([0.02, -1.55, 0.03], [-0.0216, -0.0647, 0.0098])


def _yaml_list(values: list[float], per_line: int = 4) -> str:
    chunks = [
        ", ".join(repr(float(v)) for v in values[i : i + per_line])
        for i in range(0, len(values), per_line)
    ]
    return "[" + ",\n         ".join(chunks) + "]"


def sensor_yaml(cam: Camera, model: str, body_from_camera: NDArray[np.float64]) -> str:
    return (
        "%YAML:1.0\n"
        "# General sensor definitions.\n"
        "sensor_type: camera\n"
        "comment: VI-Sensor cam0 (MT9M034)\n\n"
        "# Sensor extrinsics wrt. the body-frame.\n"
        "T_BS:\n  cols: 4\n  rows: 4\n"
        f"  data: {_yaml_list(list(body_from_camera.ravel()))}\n\n"
        "# Camera specific definitions.\n"
        "rate_hz: 20\n"
        f"resolution: [{cam.width}, {cam.height}]\n"
        "camera_model: pinhole\n"
        f"intrinsics: [{cam.fx!r}, {cam.fy!r}, {cam.cx!r}, {cam.cy!r}] #fu, fv, cu, cv\n"
        f"distortion_model: {model}\n"
        f"distortion_coefficients: [{', '.join(repr(p) for p in cam.params)}]\n"
    )


def write_euroc(original: Sequence, root: Path, model: str) -> Path:
    cam_dir = root / "mav0" / "cam0"
    (cam_dir / "data").mkdir(parents=True)
    rows = ["#timestamp [ns],filename"]
    for i, ns in enumerate(EUROC_NS[: len(original)]):
        cv2.imwrite(str(cam_dir / "data" / f"{ns}.png"), original.frame(i))
        rows.append(f"{ns},{ns}.png")
    (cam_dir / "data.csv").write_text("\n".join(rows) + "\n")
    (cam_dir / "sensor.yaml").write_text(
        sensor_yaml(original.calibration.camera, model, BODY_FROM_CAMERA)
    )
    assert original.groundtruth is not None
    world_from_body = poses(original.groundtruth) @ np.linalg.inv(BODY_FROM_CAMERA)
    gt_dir = root / "mav0" / "state_groundtruth_estimate0"
    gt_dir.mkdir()
    header = (
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], "
        "q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x "
        "[rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], "
        "b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"
    )
    lines = [header]
    for ns, m in zip(EUROC_NS, world_from_body, strict=False):
        x, y, z, w = Rotation.from_matrix(m[:3, :3]).as_quat()
        values = [*m[:3, 3], w, x, y, z, *([0.0] * 9)]
        lines.append(f"{ns}," + ",".join(repr(float(v)) for v in values))
    (gt_dir / "data.csv").write_text("\n".join(lines) + "\n")
    return root


def write_kitti(original: Sequence, dataset: Path, number: str = "05") -> Path:
    root = dataset / "sequences" / number
    (root / "image_0").mkdir(parents=True)
    for i in range(len(original)):
        cv2.imwrite(str(root / "image_0" / f"{i:06d}.png"), original.frame(i))
    (root / "times.txt").write_text("\n".join(KITTI_STAMPS[: len(original)]) + "\n")
    cam = original.calibration.camera
    p0 = [cam.fx, 0.0, cam.cx, 0.0, 0.0, cam.fy, cam.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    p1 = [*p0[:3], -0.54 * cam.fx, *p0[4:]]
    calib = [f"P{k}: " + " ".join(repr(v) for v in p) for k, p in enumerate([p0, p1, p0, p1])]
    calib.append("Tr: " + " ".join(["1.0", "0.0", "0.0", "0.0"] * 3))
    (root / "calib.txt").write_text("\n".join(calib) + "\n")
    (dataset / "poses").mkdir()
    assert original.groundtruth is not None
    rows = [" ".join(repr(float(v)) for v in m[:3].ravel()) for m in poses(original.groundtruth)]
    (dataset / "poses" / f"{number}.txt").write_text("\n".join(rows) + "\n")
    return root


# ---------------------------------------------------------------------------------------------
# Fixtures: one original per camera, rendered once.


@pytest.fixture(scope="module")
def pinhole_rgbd(tmp_path_factory: pytest.TempPathFactory) -> Sequence:
    out = tmp_path_factory.mktemp("orig") / "rgbd"
    return render_original(out, PINHOLE, [float(s) for s in RGBD_STAMPS])


@pytest.fixture(scope="module")
def fr1_original(tmp_path_factory: pytest.TempPathFactory) -> Sequence:
    out = tmp_path_factory.mktemp("orig") / "fr1"
    return render_original(
        out, published_calibration("freiburg1"), [float(s) for s in RGBD_STAMPS[:2]]
    )


EUROC_CAMERAS = {
    "radial-tangential": Camera(
        *SIZE,
        96.0,
        95.5,
        79.25,
        59.75,
        distortion="radtan",
        params=[-0.2834, 0.0739, 1.9e-4, 1.76e-5],
    ),
    "equidistant": Camera(
        *SIZE,
        70.0,
        69.8,
        80.1,
        60.2,
        distortion="equidistant",
        params=[-0.0125, 0.0432, -0.0512, 0.0213],
    ),
    "plumb_bob": Camera(
        *SIZE,
        96.0,
        95.5,
        79.25,
        59.75,
        distortion="plumb_bob",
        params=[0.2624, -0.9531, -0.0054, 0.0026, 1.1633],
    ),
}


@pytest.fixture(scope="module", params=sorted(EUROC_CAMERAS))
def euroc_original(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[str, Sequence]:
    model = str(request.param)
    cal = CameraCalibration(EUROC_CAMERAS[model], "crop", *SIZE)
    out = tmp_path_factory.mktemp("orig") / "euroc"
    return model, render_original(out, cal, [_seconds_from_ns(ns) for ns in EUROC_NS])


@pytest.fixture(scope="module")
def kitti_original(tmp_path_factory: pytest.TempPathFactory) -> Sequence:
    out = tmp_path_factory.mktemp("orig") / "kitti"
    return render_original(out, PINHOLE, [float(s) for s in KITTI_STAMPS])


# ---------------------------------------------------------------------------------------------
# The readers return the original.


def test_tum_rgbd_with_camera_txt_beside_rgb_txt(pinhole_rgbd: Sequence, tmp_path: Path) -> None:
    root = write_tum_rgbd(pinhole_rgbd, tmp_path / "recording", bag=None)
    write_camera_file(root / "camera.txt", PINHOLE)
    seq = open_sequence(root)
    assert seq.layout == "tum-rgbd"
    assert_same(seq, pinhole_rgbd)
    # The timestamps are the very doubles the six-decimal strings parse to.
    assert seq.timestamps_secs.tolist() == [float(s) for s in RGBD_STAMPS]


def test_tum_rgbd_camera_file_argument(pinhole_rgbd: Sequence, tmp_path: Path) -> None:
    root = write_tum_rgbd(pinhole_rgbd, tmp_path / "recording", bag=None)
    write_camera_file(tmp_path / "cam.txt", PINHOLE)
    assert_same(open_sequence(root, "tum-rgbd", camera_file=tmp_path / "cam.txt"), pinhole_rgbd)
    other = CameraCalibration(Camera(160, 120, 90.0, 90.0, 79.5, 59.5), "none", 160, 120)
    write_camera_file(root / "camera.txt", other)
    with pytest.raises(SequenceFormatError, match=r"camera.txt: disagrees with the camera file"):
        open_sequence(root, camera_file=tmp_path / "cam.txt")


def test_tum_rgbd_published_fr1_calibration_from_the_header(
    fr1_original: Sequence, tmp_path: Path
) -> None:
    root = write_tum_rgbd(fr1_original, tmp_path / "recording")
    seq = open_sequence(root)
    cam = seq.calibration.camera
    assert (cam.distortion, cam.params[4]) == ("plumb_bob", 1.1633)
    assert_same(seq, fr1_original)


@pytest.mark.parametrize(("name", "fx"), [("freiburg2", 520.9), ("fr3", 535.4)])
def test_tum_rgbd_published_calibration_from_the_folder_name(
    pinhole_rgbd: Sequence, tmp_path: Path, name: str, fx: float
) -> None:
    root = write_tum_rgbd(pinhole_rgbd, tmp_path / f"rgbd_dataset_{name}_desk", bag=None)
    cam = open_sequence(root).calibration.camera
    assert cam.fx == fx
    assert cam.distortion == ("none" if name == "fr3" else "plumb_bob")


def test_tum_rgbd_without_calibration_says_how_to_supply_one(
    pinhole_rgbd: Sequence, tmp_path: Path
) -> None:
    root = write_tum_rgbd(pinhole_rgbd, tmp_path / "recording", bag=None)
    with pytest.raises(SequenceFormatError, match=r"rgb.txt: .*put a camera.txt beside rgb.txt"):
        open_sequence(root)


def test_euroc_applies_t_bs_and_reads_each_distortion(
    euroc_original: tuple[str, Sequence], tmp_path: Path
) -> None:
    model, original = euroc_original
    seq = open_sequence(write_euroc(original, tmp_path / "MH_01_easy", model))
    assert seq.layout == "euroc"
    assert seq.calibration.camera.distortion == EUROC_CAMERAS[model].distortion
    assert_same(seq, original)
    # The mav0 folder itself opens the same recording.
    assert len(open_sequence(tmp_path / "MH_01_easy" / "mav0", "euroc")) == len(original)


def test_euroc_ground_truth_is_not_the_body_pose(
    euroc_original: tuple[str, Sequence], tmp_path: Path
) -> None:
    """Without T_BS the camera would sit where the IMU is: the files really differ."""
    model, original = euroc_original
    root = write_euroc(original, tmp_path / "V1", model)
    rows = (root / "mav0/state_groundtruth_estimate0/data.csv").read_text().splitlines()[1:]
    body_xyz = np.array([[float(v) for v in r.split(",")[1:4]] for r in rows])
    assert original.groundtruth is not None
    assert np.abs(body_xyz - original.groundtruth.positions).max() > 0.01


def test_kitti_poses_and_times(kitti_original: Sequence, tmp_path: Path) -> None:
    root = write_kitti(kitti_original, tmp_path / "dataset")
    seq = open_sequence(root)
    assert seq.layout == "kitti"
    assert_same(seq, kitti_original)
    assert seq.timestamps_secs.tolist() == [float(s) for s in KITTI_STAMPS]


def test_tum_mono_opens_unchanged(kitti_original: Sequence) -> None:
    seq = open_sequence(kitti_original.root)
    assert seq.layout == "tum-mono"
    assert_same(seq, kitti_original)


# ---------------------------------------------------------------------------------------------
# Detection and forcing.


def test_detection_and_forcing(kitti_original: Sequence, tmp_path: Path) -> None:
    kitti = write_kitti(kitti_original, tmp_path / "dataset")
    assert detect_layout(kitti) == "kitti"
    assert detect_layout(kitti_original.root) == "tum-mono"
    assert set(LAYOUTS) == {"tum-mono", "tum-rgbd", "euroc", "kitti"}
    with pytest.raises(FileNotFoundError, match=r"no mav0/cam0/data.csv"):
        open_sequence(kitti, "euroc")
    with pytest.raises(ValueError, match=r"unknown format 'bag'"):
        open_sequence(kitti, "bag")
    with pytest.raises(ValueError, match=r"camera file applies to tum-rgbd"):
        open_sequence(kitti, camera_file=tmp_path / "cam.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SequenceFormatError, match=r"empty: not a known sequence layout"):
        open_sequence(tmp_path / "empty")
    (kitti / "rgb.txt").write_text("1.0 rgb/1.png\n")
    with pytest.raises(SequenceFormatError, match=r"several layouts \(tum-rgbd, kitti\)"):
        open_sequence(kitti)
    assert open_sequence(kitti, "kitti").layout == "kitti"


# ---------------------------------------------------------------------------------------------
# Bad input: clear errors naming the file and line.


def test_euroc_missing_sensor_yaml(euroc_original: tuple[str, Sequence], tmp_path: Path) -> None:
    model, original = euroc_original
    root = write_euroc(original, tmp_path / "MH", model)
    (root / "mav0/cam0/sensor.yaml").unlink()
    with pytest.raises(FileNotFoundError, match=r"calibration not found: .*cam0/sensor.yaml"):
        open_sequence(root)


def test_euroc_malformed_rows_name_the_line(
    euroc_original: tuple[str, Sequence], tmp_path: Path
) -> None:
    model, original = euroc_original
    root = write_euroc(original, tmp_path / "MH", model)
    csv = root / "mav0/cam0/data.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([*lines[:2], "14036365798135x5584,a.png", *lines[3:]]) + "\n")
    with pytest.raises(SequenceFormatError, match=r"cam0/data.csv:3: expected an integer"):
        open_sequence(root)
    csv.write_text("\n".join([*lines[:3], lines[3] + ",extra", *lines[4:]]) + "\n")
    with pytest.raises(SequenceFormatError, match=r"cam0/data.csv:4: expected 'timestamp_ns,"):
        open_sequence(root)
    csv.write_text("\n".join(lines) + "\n")
    gt = root / "mav0/state_groundtruth_estimate0/data.csv"
    gt_lines = gt.read_text().splitlines()
    gt.write_text("\n".join([*gt_lines[:2], gt_lines[2].replace(",", ",nan,", 1), *gt_lines[3:]]))
    with pytest.raises(SequenceFormatError, match=r"state_groundtruth_estimate0/data.csv:3:"):
        open_sequence(root)
    yaml = root / "mav0/cam0/sensor.yaml"
    text = yaml.read_text()
    yaml.write_text(text.replace("intrinsics: [", "intrinsics: [1.0, "))
    with pytest.raises(
        SequenceFormatError, match=r"sensor.yaml:\d+: intrinsics: expected 4 values"
    ):
        open_sequence(root)
    yaml.write_text(text.replace("camera_model: pinhole", "camera_model pinhole"))
    with pytest.raises(SequenceFormatError, match=r"sensor.yaml:\d+: expected 'key: value'"):
        open_sequence(root)


def test_ground_truth_that_does_not_overlap_the_images(
    euroc_original: tuple[str, Sequence], tmp_path: Path
) -> None:
    model, original = euroc_original
    root = write_euroc(original, tmp_path / "MH", model)
    gt = root / "mav0/state_groundtruth_estimate0/data.csv"
    lines = gt.read_text().splitlines()
    shifted = [lines[0]] + [
        str(int(r.split(",", 1)[0]) + 3_600 * 10**9) + "," + r.split(",", 1)[1] for r in lines[1:]
    ]
    gt.write_text("\n".join(shifted) + "\n")
    with pytest.raises(
        SequenceFormatError, match=r"state_groundtruth_estimate0/data.csv: ground truth spans"
    ):
        open_sequence(root)


def test_tum_rgbd_bad_rows(pinhole_rgbd: Sequence, tmp_path: Path) -> None:
    root = write_tum_rgbd(pinhole_rgbd, tmp_path / "rgbd_dataset_freiburg1_xyz")
    index = root / "rgb.txt"
    lines = index.read_text().splitlines()
    index.write_text("\n".join([*lines, "1305031109.000000 rgb/missing.png"]) + "\n")
    with pytest.raises(SequenceFormatError, match=r"rgb.txt:8: image .*missing.png not found"):
        open_sequence(root)
    index.write_text("\n".join([*lines[:4], lines[5], lines[4], *lines[6:]]) + "\n")
    with pytest.raises(SequenceFormatError, match=r"rgb.txt:6: timestamps must increase"):
        open_sequence(root)


def test_kitti_pose_count_must_match(kitti_original: Sequence, tmp_path: Path) -> None:
    root = write_kitti(kitti_original, tmp_path / "dataset")
    poses_file = tmp_path / "dataset/poses/05.txt"
    lines = poses_file.read_text().splitlines()
    poses_file.write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(SequenceFormatError, match=r"05.txt: 3 poses for 4 frames"):
        open_sequence(root)
    poses_file.write_text("\n".join([*lines[:-1], "1 0 0 0 0 1 0 0 0 0 1"]) + "\n")
    with pytest.raises(SequenceFormatError, match=r"05.txt:4: expected 12 numbers"):
        open_sequence(root)


# ---------------------------------------------------------------------------------------------
# Association, as evo does it.


def test_association_matches_evo(pinhole_rgbd: Sequence, tmp_path: Path) -> None:
    from evo.core import sync
    from evo.core.trajectory import PoseTrajectory3D

    from srvo.data.layouts import associate_frames

    root = write_tum_rgbd(pinhole_rgbd, tmp_path / "recording", bag=None)
    write_camera_file(root / "camera.txt", PINHOLE)
    frames = np.array([float(s) for s in RGBD_STAMPS])
    # A 100 Hz motion-capture stream starting mid-sequence, offset by 2.3 ms.
    gt_stamps = np.arange(frames[1] - 0.02, frames[-1] + 0.05, 0.01) + 0.0023
    n = len(gt_stamps)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    write_tum(root / "groundtruth.txt", Trajectory(gt_stamps, np.zeros((n, 3)), quats))
    seq = open_sequence(root)
    assert seq.groundtruth is not None
    report = associate_frames(seq.timestamps_secs, seq.groundtruth)
    ref = PoseTrajectory3D(
        np.zeros((n, 3)), quats[:, [3, 0, 1, 2]], seq.groundtruth.timestamps_secs
    )
    est = PoseTrajectory3D(np.zeros((4, 3)), np.tile([1.0, 0, 0, 0], (4, 1)), frames)
    ref_sync, est_sync = sync.associate_trajectories(ref, est, max_diff=0.01)
    assert report.pairs == len(est_sync.timestamps) == 3  # frame 0 precedes the ground truth
    np.testing.assert_array_equal(seq.timestamps_secs[report.frame_indices], est_sync.timestamps)
    np.testing.assert_array_equal(
        seq.groundtruth.timestamps_secs[report.pose_indices], ref_sync.timestamps
    )
    assert report.max_dt_secs <= 0.005 + 1e-9
    assert re.search(r"3 of 4 frames matched to \d+ poses", str(report))


# ---------------------------------------------------------------------------------------------
# The commands that take SEQ.

# groundtruth.txt is TUM's format with %.9f values: a pose that passes through it again is exact
# to the 9th decimal of its quaternion, which moves rotation-matrix entries by a few 1e-9.
TUM_FILE_POSE_TOLERANCE = 1e-8


def test_info_names_the_layout_and_reports_the_association(
    kitti_original: Sequence,
    euroc_original: tuple[str, Sequence],
    pinhole_rgbd: Sequence,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from srvo.cli import main

    model, euroc = euroc_original
    rgbd = write_tum_rgbd(pinhole_rgbd, tmp_path / "rgbd_dataset_freiburg3_long_office")
    for path, layout in (
        (write_kitti(kitti_original, tmp_path / "dataset"), "kitti"),
        (write_euroc(euroc, tmp_path / "MH_01", model), "euroc"),
        (rgbd, "tum-rgbd"),
    ):
        assert main(["info", str(path)]) == 0
        out = capsys.readouterr().out
        assert f": {layout}, 4 frames" in out
        assert "association: 4 of 4 frames matched to 4 poses" in out
        assert main(["info", str(path), "--format", "tum-mono"]) == 1
        assert "srvo info: error:" in capsys.readouterr().err
    (rgbd / "rgb.txt").write_text("# timestamp filename\n1305031102.175304 rgb/a.png extra\n")
    assert main(["info", str(rgbd)]) == 1
    assert re.search(r"rgb.txt:2: expected 'timestamp filename', got 3", capsys.readouterr().err)


def test_convert_writes_a_tum_mono_folder(
    euroc_original: tuple[str, Sequence], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from srvo.cli import main

    model, original = euroc_original
    root = write_euroc(original, tmp_path / "MH_01", model)
    out = tmp_path / "mono"
    assert main(["convert", str(root), str(out)]) == 0
    assert "4 frames from euroc as TUM monoVO" in capsys.readouterr().out
    seq = open_sequence(out)
    assert seq.layout == "tum-mono"
    assert seq.calibration == original.calibration
    assert seq.timestamps_secs.tolist() == original.timestamps_secs.tolist()
    for i in range(len(seq)):
        np.testing.assert_array_equal(seq.frame(i), original.frame(i))
    assert seq.groundtruth is not None and original.groundtruth is not None
    assert np.abs(poses(seq.groundtruth) - poses(original.groundtruth)).max() < (
        TUM_FILE_POSE_TOLERANCE
    )
    assert main(["convert", str(root), str(out)]) == 1
    assert "exists" in capsys.readouterr().err


def test_convert_rectify_writes_pinhole_frames(fr1_original: Sequence, tmp_path: Path) -> None:
    from srvo.cli import main

    root = write_tum_rgbd(fr1_original, tmp_path / "recording")
    out = tmp_path / "mono"
    assert main(["convert", str(root), str(out), "--rectify"]) == 0
    seq = Sequence(out)
    assert seq.calibration.camera == fr1_original.rectifier.output
    assert seq.calibration.output == "none"
    expected = np.clip(np.rint(fr1_original.rectified(1, photometric=False)), 0, 255)
    np.testing.assert_array_equal(seq.frame(1), expected.astype(np.uint8))
    assert "Pinhole" in (out / "camera.txt").read_text()


def test_degrade_and_sr_take_any_layout(kitti_original: Sequence, tmp_path: Path) -> None:
    from srvo.cli import main

    root = write_kitti(kitti_original, tmp_path / "dataset")
    lr = tmp_path / "lr"
    args = ["degrade", str(root), str(lr), "--format", "kitti", "--size", "80x60"]
    assert main([*args, "--camera", "clean"]) == 0
    degraded = Sequence(lr)
    assert degraded.frame(0).shape == (60, 80)
    assert degraded.groundtruth is not None and kitti_original.groundtruth is not None
    assert np.abs(poses(degraded.groundtruth) - poses(kitti_original.groundtruth)).max() < (
        TUM_FILE_POSE_TOLERANCE
    )
    hr = tmp_path / "hr"
    assert main(["sr", str(root), str(hr), "--method", "bicubic", "--size", "320x240"]) == 0
    assert Sequence(hr).frame(3).shape == (240, 320)
    assert Sequence(hr).timestamps_secs.tolist() == kitti_original.timestamps_secs.tolist()


# ---------------------------------------------------------------------------------------------
# The files as the datasets ship them.

EUROC_CAM0_YAML = """%YAML:1.0
# General sensor definitions.
sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)

# Sensor extrinsics wrt. the body-frame.
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]

# Camera specific definitions.
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
"""


def test_euroc_cam0_sensor_yaml_as_shipped(tmp_path: Path) -> None:
    from srvo.data.layouts.euroc import read_camera_yaml

    path = tmp_path / "sensor.yaml"
    path.write_text(EUROC_CAM0_YAML)
    calibration, body_from_camera = read_camera_yaml(path)
    cam = calibration.camera
    assert (cam.width, cam.height, cam.fx, cam.cy) == (752, 480, 458.654, 248.375)
    assert cam.distortion == "radtan"
    assert cam.params == [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
    assert body_from_camera[0].tolist() == [
        0.0148655429818,
        -0.999880929698,
        0.00414029679422,
        -0.0216401454975,
    ]
    assert body_from_camera[2, 0] == -0.0257744366974
    assert calibration.rectifier().output.distortion == "none"


def test_nanosecond_stamps_keep_float64_precision() -> None:
    from srvo.data.layouts.euroc import stamps_secs_from_ns

    ns = [1403636579763555584, 1403636579813555456, 12_500_000_001]
    got = stamps_secs_from_ns(ns)
    # Correctly rounded: the double nearest to the exact decimal value.
    assert got.tolist() == [_seconds_from_ns(n) for n in ns]
    assert got[1] - got[0] == pytest.approx(0.05, abs=3e-7)  # float64 spacing at 1.4e9 s
