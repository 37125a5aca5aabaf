"""The online vignetting estimate (:mod:`srvo.vignetting`).

A rendered room with a known ``1 − 0.3 r²`` fall-off (30 % at the corners), tracked without its
``vignette.png``: the estimate must converge and recover the fall-off to within 0.02 anywhere
in the image (measured 0.0079, converged at frame 29 of 60, at 320x240; the fit alone, on
synthetic observations with 1 % noise and 5 % outliers, to 0.002).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from srvo.cli import main
from srvo.data import Sequence, SynthConfig, synthesize
from srvo.data.photometric import read_vignette
from srvo.vignetting import (
    OnlineVignette,
    VignetteObservations,
    fit_vignette,
    squared_radius,
)

FALL_OFF = 0.3
TOLERANCE = 0.02


@pytest.fixture(scope="module")
def vignetted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("vignette") / "room"
    config = SynthConfig(frames=60, width=320, height=240, scene="room", seed=1, vignette=FALL_OFF)
    synthesize(root, config)
    return root


def test_the_fit_recovers_a_known_fall_off_from_noisy_observations() -> None:
    rng = np.random.default_rng(0)
    n_points, n_frames, per_point = 400, 30, 8
    point = np.repeat(np.arange(n_points), per_point)
    frame = rng.integers(0, n_frames, size=len(point))
    r2 = rng.uniform(0.0, 1.0, size=len(point))
    log_l = rng.uniform(np.log(20), np.log(200), size=n_points)
    log_e = rng.normal(0.0, 0.2, size=n_frames)
    log_i = log_e[frame] + log_l[point] + np.log(1 - FALL_OFF * r2)
    log_i += rng.normal(0.0, 0.01, size=len(point))
    outliers = rng.random(len(point)) < 0.05  # occlusions: anything at all
    log_i[outliers] += rng.uniform(-1.0, 1.0, size=int(outliers.sum()))
    estimate = fit_vignette(VignetteObservations(point, frame, r2, log_i))
    radii2 = np.linspace(0, 1, 101)
    error = np.abs(estimate.factor(radii2) - (1 - FALL_OFF * radii2)).max()
    assert error < 0.005, error  # measured 0.0019 (1 % noise, 5 % outliers)
    assert estimate.to_dict()["corner_factor"] == pytest.approx(1 - FALL_OFF, abs=0.005)


def test_online_estimate_of_a_rendered_30_percent_fall_off(
    vignetted: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, png = tmp_path / "traj.txt", tmp_path / "vignette.png"
    args = ["vo", str(vignetted), "--out", str(out), "--no-photometric", "--json"]
    assert main([*args, "--vignette-out", str(png)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["tracked"] == 60 and summary["segments"] == 1
    report = summary["vignette"]
    assert report["source"] == "online" and report["converged"], report
    assert report["converged_at_frame"] < 40
    # converged early: the run started again from frame 0 with every frame corrected
    assert report["replayed_frames"] == report["converged_at_frame"] + 1
    truth = Sequence(vignetted).photometric.vignette  # what the renderer applied
    assert truth is not None
    assert truth.min() == pytest.approx(1 - FALL_OFF, abs=0.01)
    # The written estimate, in vignette.png's convention (brightest pixel 1).
    estimate = read_vignette(png)
    assert estimate.shape == truth.shape
    error = float(np.abs(estimate - truth).max())
    assert error < TOLERANCE, error
    assert report["estimate"]["corner_factor"] == pytest.approx(1 - FALL_OFF, abs=TOLERANCE)


def test_the_pipeline_estimates_the_vignette_as_srvo_vo_does(vignetted: Path) -> None:
    # `srvo run --no-photometric --online-vignette` (no SR): the same estimate, the same
    # corrected frames, so exactly the poses of `srvo vo` with the same options.
    from srvo.pipeline import run
    from srvo.vo import run_odometry

    streamed = run(vignetted, photometric=False, online_vignette=True, queue_size=2)
    reference = run_odometry(vignetted, photometric=False, online_vignette=True)
    np.testing.assert_array_equal(streamed.trajectory.positions, reference.trajectory.positions)
    report = streamed.summary["vignette"]
    assert report == reference.summary["vignette"]
    assert report["source"] == "online" and report["converged"], report
    assert report["replayed_frames"] > 0  # both started again, corrected, at the same frame
    assert len(streamed.rows) == 60 and [r.index for r in streamed.rows] == list(range(60))
    with pytest.raises(ValueError, match="vignette_replay_frames"):
        run(vignetted, online_vignette=True, vignette_replay_frames=-1)
    calibrated = run(vignetted, online_vignette=True, max_frames=12)
    assert calibrated.summary["vignette"] == {"source": "vignette.png"}


def test_a_replayed_run_is_the_run_corrected_from_its_first_frame(vignetted: Path) -> None:
    # The replay must leave nothing of the uncorrected first pass: the same poses as a fresh
    # engine fed every frame divided by the final (frozen) estimate from the start.
    from srvo._srvo import Odometry
    from srvo.vo import run_odometry

    replayed = run_odometry(vignetted, photometric=False, online_vignette=True)
    report = replayed.summary["vignette"]
    assert report["replayed_frames"] == report["converged_at_frame"] + 1 > 1
    assert replayed.summary["frames"] == replayed.summary["tracked"] == 60
    seq = Sequence(vignetted)
    camera = seq.rectifier.output
    correction = (1.0 / replayed.vignette.image(camera.width, camera.height)).astype(np.float32)
    odometry = Odometry(camera, "default")
    exposures = seq.exposures_ms
    for i in range(len(seq)):
        image = np.asarray(seq.rectified(i, photometric=False) * correction, dtype=np.float32)
        exposure = None if exposures is None else float(exposures[i])
        odometry.track(image, float(seq.timestamps_secs[i]), exposure)
    _, _, poses = odometry.trajectory()
    np.testing.assert_array_equal(replayed.trajectory.positions, poses[:, :3, 3])
    # Without the replay the first frames were tracked uncorrected: other poses.
    single = run_odometry(
        vignetted, photometric=False, online_vignette=True, vignette_replay_frames=0
    )
    assert single.summary["vignette"]["replayed_frames"] == 0
    assert single.summary["vignette"]["converged_at_frame"] == report["converged_at_frame"]
    assert not np.array_equal(single.trajectory.positions, replayed.trajectory.positions)
    with pytest.raises(ValueError, match="vignette_replay_frames"):
        run_odometry(vignetted, online_vignette=True, vignette_replay_frames=-1)


def test_srvo_run_takes_the_photometric_options(
    vignetted: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["run", str(vignetted), "--out", str(tmp_path / "run"), "--max-frames", "12"]
    assert main([*args, "--no-photometric", "--online-vignette", "--no-plot", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)["run"]
    assert summary["vignette"]["source"] == "online"
    assert summary["frames"] == 12


def test_with_the_true_vignette_applied_there_is_nothing_to_estimate(
    vignetted: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "traj.txt"
    code = main(
        [
            *("vo", str(vignetted), "--out", str(out)),
            *("--vignette-out", str(tmp_path / "v.png"), "--max-frames", "12"),
        ]
    )
    assert code == 1
    assert "no vignette estimate to write" in capsys.readouterr().err
    assert not out.exists()


def test_bad_input_is_refused() -> None:
    online = OnlineVignette(32, 24, np.eye(3))
    with pytest.raises(ValueError, match=r"expected a \(24, 32\) frame"):
        online.add(0, np.zeros((24, 31), dtype=np.float32))
    empty = np.zeros(10)
    too_few = VignetteObservations(empty.astype(np.intp), empty.astype(np.intp), empty, empty)
    with pytest.raises(ValueError, match="at least 100"):
        fit_vignette(too_few)
    with pytest.raises(ValueError, match="max_frames"):
        OnlineVignette(32, 24, np.eye(3), max_frames=1)
    corner = squared_radius(np.array([0.0]), np.array([0.0]), 32, 24)
    assert corner[0] == pytest.approx((15.5**2 + 11.5**2) / (0.5 * np.hypot(32, 24)) ** 2)
