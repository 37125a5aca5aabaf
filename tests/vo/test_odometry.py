"""The streaming odometry (`srvo.Odometry`, `srvo vo`) on a short rendered sequence."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from srvo._srvo import Camera, Odometry
from srvo.cli import main
from srvo.data import Sequence, SynthConfig, synthesize
from srvo.vo import parse_setting, run_odometry

# Past 50 frames: a pose whose rotation drifts off SO(3) (the motion model's feedback) first
# shows there, as a lost scale.
FRAMES = 60


@pytest.fixture(scope="module")
def room(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("vo") / "room"
    synthesize(root, SynthConfig(frames=FRAMES, width=640, height=480, scene="room", seed=1))
    return root


@pytest.fixture(scope="module")
def run(room: Path) -> dict[str, object]:
    result = run_odometry(room)
    return {"run": result}


def test_initialises_tracks_every_frame_and_stays_accurate(run: dict[str, object]) -> None:
    r = run["run"]
    s = r.summary  # type: ignore[attr-defined]
    # The initialiser needs a few frames of parallax; every frame after it is tracked, and
    # the frames it saw get their poses once the map exists (tracked against the first
    # keyframe), so every frame ends with a pose.
    statuses = r.statuses  # type: ignore[attr-defined]
    assert 1 <= s["backfilled"] <= 15, s
    assert all(st == "tracking" for st in statuses), statuses
    assert len(r.trajectory) == FRAMES  # type: ignore[attr-defined]
    assert s["lost"] == 0
    assert s["keyframes"] >= 5
    # Measured 0.25 mm = 0.025 % of the 1.0 m path on this render (2026-12-16); the bound
    # leaves room for machine-dependent float rounding, not for a broken system (a scale
    # that jumps between optimisations gave several percent, a diverged one tens).
    assert s["ate_percent_of_length"] < 0.3, s
    assert np.isfinite(r.trajectory.positions).all()  # type: ignore[attr-defined]


def test_a_forward_corridor_initialises_into_the_right_basin(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    # Continued frame by frame from a tiny baseline, the two-view initialisation of this
    # forward-moving corridor settled on a yaw + sideways solution (5° of false rotation at
    # hand-over, 0.8° per frame after, ATE 8 % of the path); the fresh start from rest at the
    # check finds the true one (0.004°).
    root = tmp_path_factory.mktemp("vo") / "corridor"
    synthesize(root, SynthConfig(frames=20, width=640, height=480, scene="corridor", seed=3))
    r = run_odometry(root)
    s = r.summary
    assert s["lost"] == 0
    assert s["tracked"] >= 10, s
    assert s["ate_percent_of_length"] < 0.3, s


def test_an_initialisation_that_pushes_the_points_to_infinity_is_refused(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    # On this 320x240 room (the paper suite's degradation), the fresh start from rest at the
    # initialisation check reached a lower RMSE than the continued solution with a
    # translation of 52 mean depths (the points near infinity); taken, it gave 23 % of the
    # path over 24 frames (0.7 m off over the suite's 300). Such a solution is now refused.
    from srvo.data.degrade import DegradeConfig, degrade_sequence

    root = tmp_path_factory.mktemp("vo")
    synthesize(root / "render", SynthConfig(frames=24, width=704, height=528, scene="room", seed=2))
    degrade_sequence(
        root / "render", root / "low", DegradeConfig(320, 240, seed=2000, camera="paper")
    )
    s = run_odometry(root / "low").summary
    assert s["lost"] == 0
    assert s["tracked"] >= 20, s
    # Measured 0.3 mm = 0.08 % of the 0.8 m path (2026-12-21).
    assert s["ate_percent_of_length"] < 0.5, s


def test_frames_of_a_failed_initialisation_try_are_tracked_backwards(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    # The first 40 frames of the hard suite's open s3 at 704x528 through the `mild` camera
    # (blur, noise, JPEG, exposure drift, vignetting; the true calibration applied): the first
    # initialisation try fails and a later one succeeds at frame 10. The failed try's frames
    # used to stay `initializing` (30 of 40 tracked); now they are tracked backwards from the
    # first keyframe along the extrapolated path (measured 2026-12-21: 40 of 40, 20
    # backfilled, per-frame errors 0.5-1.2 mm on the first ten, ATE 0.05 % of the 1.3 m path).
    from srvo.data.suites import build_suite

    root = tmp_path_factory.mktemp("vo") / "hard"
    build_suite(
        "hard",
        root,
        frames=40,
        sequences=lambda s: s.scene == "open" and s.seed == 3,
        inputs=lambda i: (i.width, i.height, i.preset) == (704, 528, "mild"),
        subset="open s3 704x528 mild (test)",
    )
    s = run_odometry(root / "open_s3_704x528" / "704x528_mild").summary
    assert s["lost"] == 0 and s["segments"] == 1, s
    assert s["tracked"] == 40, s
    assert s["backfilled"] > 10, s  # more than the successful try's own frames
    assert s["ate_percent_of_length"] < 0.2, s


def test_results_do_not_depend_on_the_thread_count(room: Path, tmp_path: Path) -> None:
    # Linearisation and tracing run on rayon's pool in fixed-size tasks summed in point
    # order, so the bytes out must not change with the pool's size (a process each: the pool
    # is sized once per process).
    outputs = []
    for threads in (1, 2):
        out = tmp_path / f"traj_{threads}.txt"
        env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
        cmd = [sys.executable, "-m", "srvo", "vo", str(room), "--out", str(out)]
        subprocess.run([*cmd, "--max-frames", "30"], env=env, check=True, capture_output=True)
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]
    assert len(outputs[0].splitlines()) >= 25


def test_every_pose_is_rigid(room: Path) -> None:
    # A rotation block that is not orthonormal (det ≠ 1) is a pose with a hidden scale; it grew
    # geometrically through the motion model before poses were renormalised (det 0.99 at frame
    # 53, 0.61 at 59 on this render).
    seq = Sequence(room)
    odo = Odometry(_camera(seq))
    stamps, exposures = seq.timestamps_secs, seq.exposures_ms
    assert exposures is not None
    results = [
        odo.track(seq.rectified(i), float(stamps[i]), float(exposures[i])) for i in range(FRAMES)
    ]
    _, _, poses = odo.trajectory()
    _, _, keyframes = odo.keyframes()
    for pose in [r.pose for r in results] + list(poses) + list(keyframes):
        rotation = pose[:3, :3]
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-9)
        assert abs(np.linalg.det(rotation) - 1.0) < 1e-9


def test_results_are_deterministic(room: Path, run: dict[str, object]) -> None:
    again = run_odometry(room, max_frames=FRAMES)
    first = run["run"]
    np.testing.assert_array_equal(again.trajectory.positions, first.trajectory.positions)  # type: ignore[attr-defined]


def _camera(seq: Sequence) -> Camera:
    return seq.rectifier.output


def test_a_black_or_noise_frame_is_lost_not_nan(room: Path) -> None:
    seq = Sequence(room)
    odo = Odometry(_camera(seq))
    rng = np.random.default_rng(0)
    stamps = seq.timestamps_secs
    exposures = seq.exposures_ms
    assert exposures is not None
    statuses = []
    for i in range(30):
        image = seq.rectified(i)
        if i == 20:
            image = np.zeros_like(image)
        if i == 24:
            image = rng.uniform(0, 255, image.shape).astype(np.float32)
        r = odo.track(image, float(stamps[i]), float(exposures[i]))
        assert np.isfinite(r.pose).all()
        statuses.append(r.status)
    assert statuses[20] == "lost"
    assert statuses[24] == "lost"
    assert "tracking" in statuses[21:24]
    assert statuses[-1] == "tracking"
    _, _, poses = odo.trajectory()
    assert np.isfinite(poses).all()


def test_bad_frames_raise_value_error_naming_the_problem(room: Path) -> None:
    seq = Sequence(room)
    odo = Odometry(_camera(seq))
    image = seq.rectified(0)
    with pytest.raises(ValueError, match="shape"):
        odo.track(image[:-2], 0.0)
    with pytest.raises(ValueError, match="float32"):
        odo.track(image.astype(np.float64), 0.0)
    bad = image.copy()
    bad[3, 5] = np.nan
    with pytest.raises(ValueError, match=r"pixel \(5, 3\)"):
        odo.track(bad, 0.0)
    with pytest.raises(ValueError, match="timestamp"):
        odo.track(image, float("nan"))
    odo.track(image, 0.0, 10.0)
    with pytest.raises(ValueError, match="exposure"):
        odo.track(image, 0.1)
    with pytest.raises(ValueError, match="preset"):
        Odometry(_camera(seq), "slow")
    with pytest.raises(ValueError, match="unknown key"):
        Odometry(_camera(seq), {"points": 3})
    distorted = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, distortion="fov", params=[0.9])
    with pytest.raises(ValueError, match="rectified"):
        Odometry(distorted)


def test_fast_preset_works_at_dso_fast_resolution(room: Path) -> None:
    # DSO's preset 2/3 runs at 424×320 whatever the input: the fast preset reduces 640×480
    # frames by pixel area before anything sees them, and poses stay in the same world (the
    # camera is scaled with the frame, so the trajectory is as accurate as a native run).
    seq = Sequence(room)
    stamps, exposures = seq.timestamps_secs, seq.exposures_ms
    assert exposures is not None
    odo = Odometry(_camera(seq), "fast")
    wc = odo.working_camera
    assert (wc.width, wc.height) == (424, 320)
    np.testing.assert_allclose(wc.fx, _camera(seq).fx * 424 / 640)
    full = Odometry(_camera(seq), {"preset": "fast", "max_working_pixels": 0})
    assert (full.working_camera.width, full.working_camera.height) == (640, 480)
    for i in range(FRAMES):
        r = odo.track(seq.rectified(i), float(stamps[i]), float(exposures[i]))
        assert r.status in ("initializing", "tracking"), (i, r.status)
    assert odo.statuses().count("tracking") == FRAMES
    _, t, poses = odo.trajectory()
    truth = seq.groundtruth
    assert truth is not None
    from srvo.vo import ate_summary, trajectory_from_matrices

    segments = np.asarray(odo.trajectory_segments(), dtype=np.int64)
    s = ate_summary(truth, trajectory_from_matrices(t, poses), segments)
    # Measured 0.067 % of the 1.0 m path (2026-12-21; OpenCV's INTER_AREA reduction fed to a
    # 424×320 camera: 0.072 %); a camera left unscaled with the frame (640×480 focal lengths
    # on 424×320 pixels) gave 10.6 %.
    assert s["ate_percent_of_length"] < 0.5, s
    with pytest.raises(ValueError, match="shape"):
        odo.track(np.zeros((320, 424), np.float32), 99.0, 20.0)


def test_reset_starts_a_new_initialisation(room: Path) -> None:
    seq = Sequence(room)
    odo = Odometry(_camera(seq), "fast")
    for i in range(15):
        odo.track(seq.rectified(i), float(seq.timestamps_secs[i]))
    odo.reset()
    assert not odo.is_initialized
    assert odo.num_frames == 0
    r = odo.track(seq.rectified(15), float(seq.timestamps_secs[15]))
    assert r.status == "initializing"


def test_srvo_vo_writes_trajectory_keyframes_points(
    room: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "traj.txt"
    kf = tmp_path / "kf.txt"
    ply = tmp_path / "points.ply"
    code = main(
        [
            "vo",
            str(room),
            "--out",
            str(out),
            "--max-frames",
            "25",
            "--keyframes-out",
            str(kf),
            "--points-out",
            str(ply),
            "--json",
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 25
    assert summary["tracked"] + summary["initializing"] + summary["lost"] == 25
    rows = [line for line in out.read_text().splitlines() if not line.startswith("#")]
    assert len(rows) == summary["tracked"]
    assert len(rows[0].split()) == 8
    assert ply.read_text().startswith("ply\n")
    assert kf.exists()
    assert "ate_sim3_m" in summary


def test_srvo_vo_rejects_bad_options(room: Path, tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        main(["vo", str(room), "--out", str(tmp_path / "t.txt"), "--max-frames", "0"])
    assert main(["vo", str(tmp_path / "missing"), "--out", str(tmp_path / "t.txt")]) == 1


def test_srvo_vo_set_overrides_engine_settings(
    room: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def run(*sets: str) -> dict[str, object]:
        args = ["vo", str(room), "--out", str(tmp_path / "t.txt"), "--max-frames", "20", "--json"]
        for s in sets:
            args += ["--set", s]
        assert main(args) == 0
        return json.loads(capsys.readouterr().out)

    plain = run()
    # A window of at most 3 keyframes gives another trajectory than the preset's 7, and the
    # summary says which settings ran.
    small = run("max_keyframes=3", "min_keyframes=2", "huber=12.5")
    assert small["settings"] == {"max_keyframes": 3, "min_keyframes": 2, "huber": 12.5}
    assert plain["settings"] == {}
    assert small["ate_sim3_m"] != plain["ate_sim3_m"]
    # A typo is refused with the known keys; a bad value by argparse; neither writes a file.
    assert main(["vo", str(room), "--out", str(tmp_path / "u.txt"), "--set", "hubr=3"]) == 1
    assert "unknown key" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["vo", str(room), "--out", str(tmp_path / "u.txt"), "--set", "huber=abc"])
    with pytest.raises(SystemExit):
        main(["vo", str(room), "--out", str(tmp_path / "u.txt"), "--set", "huber"])
    assert not (tmp_path / "u.txt").exists()


@pytest.mark.parametrize(
    ("key", "flipped"), [("prune_immature", False), ("drop_outlier_residuals", True)]
)
def test_dso_deletion_rules_reach_the_engine(room: Path, key: str, flipped: bool) -> None:
    # DSO's deletion of immature points (on by default) and of outlier residuals (off)
    # changes what the window keeps, and so the trajectory; a non-bool value is refused by name.
    plain = run_odometry(room)
    switched = run_odometry(room, settings={key: flipped})
    assert switched.summary["tracked"] == plain.summary["tracked"] == FRAMES
    assert not np.array_equal(switched.trajectory.positions, plain.trajectory.positions)
    with pytest.raises(ValueError, match=key):
        run_odometry(room, settings={key: 2})


def test_min_idepth_lets_points_pass_infinity_and_is_checked(room: Path) -> None:
    # Points may sit beyond infinity in the window; none of them reaches the point cloud
    # (no finite position), and a floor outside [-1, 0] is refused by name.
    run = run_odometry(room, settings={"min_idepth": -0.2})
    assert run.summary["tracked"] == FRAMES
    assert np.isfinite(run.trajectory.positions).all()
    assert np.isfinite(run.points).all() and len(run.points) > 0
    for bad in (0.5, -2.0, float("nan")):
        with pytest.raises(ValueError, match="min_idepth"):
            run_odometry(room, settings={"min_idepth": bad})


def test_parse_setting_types() -> None:
    assert parse_setting("huber=9") == ("huber", 9)
    assert parse_setting(" huber = 9.5 ") == ("huber", 9.5)
    assert parse_setting("first_estimate_jacobians=False") == ("first_estimate_jacobians", False)
    for bad in ("=3", "huber", "huber=nan", "huber=inf", "huber=x"):
        with pytest.raises(ValueError, match=r"KEY=VALUE|number"):
            parse_setting(bad)


def test_srvo_vo_checks_its_outputs_before_running(
    room: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A folder that does not exist: a clear error, and no run first (it would be lost).
    missing = tmp_path / "no_such_folder" / "t.txt"
    assert main(["vo", str(room), "--out", str(missing)]) == 1
    err = capsys.readouterr().err
    assert "does not exist" in err and "no_such_folder" in err
    kf_missing = tmp_path / "gone" / "kf.txt"
    args = ["vo", str(room), "--out", str(tmp_path / "t.txt"), "--keyframes-out", str(kf_missing)]
    assert main(args) == 1
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "t.txt").exists()
    # An existing file of the input folder is never replaced.
    times = room / "times.txt"
    before = times.read_bytes()
    assert main(["vo", str(room), "--out", str(times)]) == 1
    assert "input" in capsys.readouterr().err
    assert times.read_bytes() == before


def test_no_photometric_ignores_the_calibration_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from srvo.data.degrade import DegradeConfig, degrade_sequence

    render = tmp_path / "render"
    synthesize(render, SynthConfig(frames=16, width=176, height=132, scene="room", seed=1))
    seq = tmp_path / "vignette"
    degrade_sequence(render, seq, DegradeConfig(176, 132, seed=3, camera="vignette"))
    assert (seq / "vignette.png").is_file()
    calibrated = run_odometry(seq)
    raw = run_odometry(seq, photometric=False)
    assert calibrated.summary["photometric_calibration"] is True
    assert raw.summary["photometric_calibration"] is False
    # The raw frames keep their 20 % corner fall-off: a different input, other poses.
    assert len(calibrated.trajectory) and len(raw.trajectory)
    assert not np.array_equal(calibrated.trajectory.positions[-1], raw.trajectory.positions[-1])
    out = tmp_path / "t.txt"
    assert main(["vo", str(seq), "--out", str(out), "--no-photometric", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["photometric_calibration"] is False
    rows = [line for line in out.read_text().splitlines() if not line.startswith("#")]
    assert len(rows) == len(raw.trajectory)
    np.testing.assert_allclose(
        [float(v) for v in rows[-1].split()[1:4]], raw.trajectory.positions[-1], atol=1e-8
    )


def test_salt_and_pepper_impulses_are_filtered_before_tracking(room: Path) -> None:
    # 2 % of the pixels set to 0 or 255 in every frame (five times the paper's density). The
    # engine's switching median replaces them before anything sees the frame, and the run
    # stays within the clean test's bound; with the filter off (impulse_threshold 0) the same
    # frames gave 8.5 % of the path (2026-12-21).
    seq = Sequence(room)
    rng = np.random.default_rng(3)
    odo = Odometry(_camera(seq))
    for i in range(FRAMES):
        image = seq.rectified(i)
        hit = rng.random(image.shape) < 0.02
        image[hit] = np.where(rng.random(int(hit.sum())) < 0.5, 0.0, 255.0)
        r = odo.track(image, float(seq.timestamps_secs[i]), float(seq.exposures_ms[i]))
        assert r.status in ("initializing", "tracking"), (i, r.status, r.loss_reason)
    _, t, poses = odo.trajectory()
    from srvo.vo import ate_summary, trajectory_from_matrices

    assert len(t) == FRAMES
    summary = ate_summary(seq.groundtruth, trajectory_from_matrices(t, poses), np.zeros(FRAMES))
    assert summary["ate_percent_of_length"] < 0.3, summary
    with pytest.raises(ValueError, match="impulse_threshold"):
        Odometry(_camera(seq), {"impulse_threshold": -1.0})
    with pytest.raises(ValueError, match="impulse_min_fraction"):
        Odometry(_camera(seq), {"impulse_min_fraction": 1.5})


def test_impulse_filter_leaves_a_clean_frame_alone(room: Path) -> None:
    # A clean render flags a handful of genuine local extrema (at most 0.018 % of the pixels on
    # the ideal suite); below impulse_min_fraction (5e-4) the frame is not touched, so on clean
    # input the filter is inert: the same trajectory as with the filter off.
    seq = Sequence(room)

    def run(config: dict[str, float]) -> np.ndarray:
        odo = Odometry(_camera(seq), config)
        for i in range(FRAMES):
            odo.track(seq.rectified(i), float(seq.timestamps_secs[i]), float(seq.exposures_ms[i]))
        return odo.trajectory()[2]

    off = run({"impulse_threshold": 0.0})
    np.testing.assert_array_equal(run({}), off)
    # The fixture has such extrema: filtering every flagged pixel changes the run.
    assert not np.array_equal(run({"impulse_min_fraction": 0.0}), off)
