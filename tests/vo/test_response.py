"""The online gamma response estimate (:mod:`srvo.response`) and its use by ``srvo vo``.

A 60-frame 320x240 room recorded through the ``mild`` camera (γ = 1.8, ±0.25-stop exposure
drift, 20 % vignetting, noise, blur, JPEG), tracked without its ``pcalib.txt`` /
``vignette.png``: the estimate must find the gamma within :data:`GAMMA_TOLERANCE` (measured
1.730 here, refined from a first 1.545 on a third pass; 1.73-1.83 over six seeds of this
fixture, whose first estimates, 1.53-1.79, would fail it: the first pass tracks gamma'd
frames under the linear exposure prior, which pulls the estimate toward 1, and the refit on
the linearised replay removes that, see ``bench/results/vo_response.md``), and the vignette
it reports, in the linear domain, the true 20 % (within 0.03; measured 0.800 at the corner
against the 0.884 of the recorded-domain fit). A linear camera with a drifting exposure must
give γ̂ ≈ 1 and constant or missing exposures an unobservable response and unchanged poses.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from srvo.cli import main
from srvo.data import DegradeConfig, Sequence, SynthConfig, degrade_sequence, synthesize
from srvo.data.photometric import PhotometricCalibration, read_pcalib, read_vignette
from srvo.response import (
    MAX_SLOPE_STDERR,
    MIN_LOG_EXPOSURE_SPREAD,
    ResponseEstimate,
    fit_gamma_response,
    write_response_estimate,
)
from srvo.vignetting import OnlineVignette, VignetteEstimate
from srvo.vo import response_summary, run_odometry

GAMMA = 1.8
GAMMA_TOLERANCE = 0.1
CORNER = 0.8  # the mild camera's 1 - 0.2 r² at r = 1


@pytest.fixture(scope="module")
def render(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("response") / "render"
    synthesize(root, SynthConfig(frames=60, width=320, height=240, scene="room", seed=1))
    return root


@pytest.fixture(scope="module")
def gamma_camera(render: Path) -> Path:
    root = render.parent / "mild"
    degrade_sequence(render, root, DegradeConfig(320, 240, seed=1, camera="mild"))
    return root


@pytest.fixture(scope="module")
def constant_exposure(render: Path) -> Path:
    """A linear camera with 30 % vignetting and a fixed exposure: the vignette converges, the
    response is unobservable because the exposures vary too little."""
    root = render.parent / "constant"
    synthesize(root, SynthConfig(frames=60, width=320, height=240, seed=1, vignette=0.3))
    return root


@pytest.fixture(scope="module")
def gamma_run(gamma_camera: Path) -> object:
    return run_odometry(gamma_camera, photometric=False, online_vignette=True)


def _positions(run: object) -> np.ndarray:
    return np.asarray(run.trajectory.positions)  # type: ignore[attr-defined]


def test_the_line_fit_recovers_a_known_slope_from_noisy_grouped_estimates() -> None:
    rng = np.random.default_rng(0)
    n, groups = 120, 4
    group = np.repeat(np.arange(groups), n // groups)
    log_t = 0.1 * np.sin(np.linspace(0, 6, n)) + rng.normal(0, 0.01, n)
    log_e = log_t / GAMMA + rng.normal(0, 0.001, n) + rng.normal(0, 1, groups)[group]
    log_e[::17] += 0.2  # badly fitted frames
    estimate = fit_gamma_response(log_e, 10.0 * np.exp(log_t), group)
    assert estimate.observable and estimate.reason is None
    assert estimate.gamma == pytest.approx(GAMMA, abs=0.03)  # measured 1.811
    assert estimate.slope_stderr < 0.005  # so 0.03 on γ is 3 standard errors
    lut = estimate.inverse_response()
    assert lut.shape == (256,) and lut[0] == 0 and lut[-1] == pytest.approx(255)
    assert lut[128] == pytest.approx(255 * (128 / 255) ** estimate.gamma, rel=1e-5)
    # Without group offsets the same data would have given nonsense: they are needed.
    assert not fit_gamma_response(log_e, 10.0 * np.exp(log_t)).observable


def test_a_fit_on_linearised_frames_composes_with_their_linearisation() -> None:
    # Frames linearised with 1.6 read 255 (E/255)^(1.6/1.8): slope 1.6/1.8, gamma 1.6/slope.
    rng = np.random.default_rng(2)
    log_t = 0.1 * np.sin(np.linspace(0, 6, 60))
    applied = 1.6
    log_e = log_t * applied / GAMMA + rng.normal(0, 0.001, 60)
    estimate = fit_gamma_response(log_e, 10.0 * np.exp(log_t), linearized_with=applied)
    assert estimate.slope == pytest.approx(applied / GAMMA, abs=0.005)
    assert estimate.gamma == pytest.approx(GAMMA, abs=0.01)
    assert estimate.linearized_with == applied
    lut = estimate.inverse_response()  # of the raw frames, the composition
    assert lut[128] == pytest.approx(255 * (128 / 255) ** estimate.gamma, rel=1e-5)
    with pytest.raises(ValueError, match="linearized_with"):
        fit_gamma_response(log_e, np.ones(60), linearized_with=0.0)


def test_the_gamma_standard_error_is_the_spread_of_the_estimates() -> None:
    # Independent of the code's formula: over repeated noise draws (frames linearised with
    # 1.6, as on the refit) the estimates' standard deviation is what gamma_stderr says.
    rng = np.random.default_rng(0)
    log_t = 0.1 * np.sin(np.linspace(0, 6, 60))
    fits = [
        fit_gamma_response(
            log_t * 1.6 / GAMMA + rng.normal(0, 0.003, 60),
            10.0 * np.exp(log_t),
            linearized_with=1.6,
        )
        for _ in range(400)
    ]
    gammas = np.array([f.gamma for f in fits], dtype=np.float64)
    stderrs = np.array([f.gamma_stderr for f in fits])
    assert float(np.median(stderrs)) == pytest.approx(float(gammas.std(ddof=1)), rel=0.15)


def test_a_zero_slope_has_no_gamma_stderr_and_a_strict_json_summary() -> None:
    flat = fit_gamma_response(np.zeros(30), np.linspace(8, 12, 30))  # slope exactly 0
    assert flat.slope == 0.0 and not flat.observable and "outside" in str(flat.reason)
    assert math.isnan(flat.gamma_stderr)
    summary = flat.to_dict()
    assert summary["gamma_stderr"] is None
    json.dumps(summary, allow_nan=False)  # strict JSON: no NaN
    assert math.isnan(ResponseEstimate(None, slope=math.inf).gamma_stderr)


def test_the_standard_error_bound_means_the_same_on_a_refit() -> None:
    # Frames linearised with 1.6 have log exposures 1.6 times the recorded ones: the same
    # data, so the same gamma, standard error and verdict, though the slope's standard error
    # is 1.6 times larger (here beyond the bound, which is on 1/gamma).
    rng = np.random.default_rng(3)
    log_t = rng.normal(0, 0.02, 30)
    log_e = log_t / GAMMA + rng.normal(0, 0.004, 30)
    recorded = fit_gamma_response(log_e, 10.0 * np.exp(log_t))
    assert MAX_SLOPE_STDERR / 1.6 < recorded.slope_stderr < MAX_SLOPE_STDERR  # measured 0.032
    refit = fit_gamma_response(1.6 * log_e, 10.0 * np.exp(log_t), linearized_with=1.6)
    assert refit.slope_stderr > MAX_SLOPE_STDERR
    assert recorded.observable and refit.observable, refit.reason
    assert refit.gamma == pytest.approx(recorded.gamma)
    assert refit.gamma_stderr == pytest.approx(recorded.gamma_stderr)
    # Noisier, both are refused alike, and the message gives 1/gamma's standard error.
    noisy = log_e + rng.normal(0, 0.01, 30)
    refused = [
        fit_gamma_response(g * noisy, 10.0 * np.exp(log_t), linearized_with=g) for g in (1, 1.6)
    ]
    assert not any(f.observable for f in refused)
    verdicts = [str(f.reason).split(" (from")[0] for f in refused]  # then each fit's own scale
    assert verdicts[0] == verdicts[1] and "1/gamma = 0.476 +- 0.114" in verdicts[0], verdicts


def test_unobservable_outcomes_say_why() -> None:
    log_e = np.zeros(30)
    none = fit_gamma_response(log_e, None)
    assert not none.observable and "no exposures" in str(none.reason)
    constant = fit_gamma_response(log_e, np.full(30, 10.0))
    assert not constant.observable and "vary too little" in str(constant.reason)
    assert constant.log_exposure_spread < MIN_LOG_EXPOSURE_SPREAD
    few = fit_gamma_response(log_e[:5], np.linspace(8, 12, 5))
    assert not few.observable and "5 frames" in str(few.reason)
    rng = np.random.default_rng(1)  # a spread, but estimates that do not follow it
    t = 10 * np.exp(rng.normal(0, 0.02, 30))
    noisy = fit_gamma_response(rng.normal(0, 0.05, 30), t)
    assert not noisy.observable and "too uncertain" in str(noisy.reason)
    assert "standard error" in str(noisy.reason) and "vary too little" not in str(noisy.reason)
    with pytest.raises(ValueError, match="no response estimate"):
        none.inverse_response()
    assert none.to_dict()["gamma"] is None and none.to_dict()["slope"] is None


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="as many"):
        fit_gamma_response(np.zeros(20), np.ones(19))
    with pytest.raises(ValueError, match="positive"):
        fit_gamma_response(np.zeros(20), np.zeros(20))
    with pytest.raises(ValueError, match="finite"):
        fit_gamma_response(np.full(20, np.nan), np.ones(20))
    with pytest.raises(ValueError, match="iterations"):
        fit_gamma_response(np.zeros(20), np.ones(20), iterations=0)


def test_a_vignette_fitted_through_a_gamma_is_raised_back_to_the_linear_one() -> None:
    r2 = np.linspace(0, 1, 11)
    linear = 1 - 0.2 * r2
    # What the fit finds on gamma'd frames: log V / γ, a polynomial fit of it.
    coefficients = np.polynomial.polynomial.polyfit(r2, np.log(linear) / GAMMA, [1, 2, 3])[1:]
    recorded = VignetteEstimate(tuple(coefficients), 0, 0, 0, 0.0)  # type: ignore[arg-type]
    assert recorded.factor(1.0) == pytest.approx(CORNER ** (1 / GAMMA), abs=1e-4)
    np.testing.assert_allclose(recorded.raised(GAMMA).factor(r2), linear, atol=1e-4)


def test_the_online_estimate_finds_the_gamma_and_linearises_the_replay(
    gamma_camera: Path, gamma_run: object
) -> None:
    s = gamma_run.summary  # type: ignore[attr-defined]
    assert s["tracked"] == 60 and s["segments"] == 1
    report = s["response"]
    assert report["source"] == "online" and "reason" not in report, report
    assert report["refit_reason"] is None, report
    assert abs(report["gamma"] - GAMMA) < GAMMA_TOLERANCE, report
    # The first estimate was off by more than the restart tolerance: a third pass applied
    # the refined one.
    assert report["passes"] == 3 and report["applied_gamma"] == report["gamma"], report
    assert abs(report["first_gamma"] - GAMMA) > GAMMA_TOLERANCE, report
    vignette = s["vignette"]
    assert vignette["replayed_frames"] == vignette["converged_at_frame"] + 1
    assert vignette["domain"] == "linearized"
    assert vignette["estimate"]["corner_factor"] == pytest.approx(CORNER, abs=0.03)
    # Without the response the fit stays in the recorded domain, V^(1/γ): brighter corners.
    before = run_odometry(
        gamma_camera, photometric=False, online_vignette=True, online_response=False
    )
    assert before.summary["response"]["source"] == "none"
    assert before.summary["vignette"]["domain"] == "recorded"
    assert before.summary["vignette"]["estimate"]["corner_factor"] > CORNER + 0.05
    assert not np.array_equal(_positions(before), _positions(gamma_run))
    # Never a third pass: the first estimate stays applied, the refined one is reported.
    two = run_odometry(
        gamma_camera, photometric=False, online_vignette=True, response_restart_tolerance=math.inf
    ).summary["response"]
    assert two["passes"] == 2 and two["applied_gamma"] == two["first_gamma"], two
    assert two["gamma"] == report["gamma"]  # the same refit, on the same second pass


def test_a_linearised_replay_is_the_run_linearised_from_its_first_frame(
    gamma_camera: Path, gamma_run: object
) -> None:
    # The frames after the replay are exactly the data layer's pcalib path (G⁻¹ on the raw
    # frame, then rectified) divided by the vignette raised to γ̂.
    from srvo._srvo import Odometry

    seq = Sequence(gamma_camera)
    camera = seq.rectifier.output
    applied = gamma_run.summary["response"]["applied_gamma"]  # type: ignore[attr-defined]
    linear = PhotometricCalibration(
        (255 * (np.arange(256) / 255) ** applied).astype(np.float32), None
    )
    vignette = gamma_run.vignette  # type: ignore[attr-defined]
    correction = (1.0 / vignette.image(camera.width, camera.height)).astype(np.float32)
    odometry = Odometry(camera, "default")
    exposures = seq.exposures_ms
    assert exposures is not None
    for i in range(len(seq)):
        image = seq.rectifier.rectify(linear.correct(seq.frame(i)))
        image = np.asarray(image * correction, dtype=np.float32)
        odometry.track(image, float(seq.timestamps_secs[i]), float(exposures[i]))
    _, _, poses = odometry.trajectory()
    np.testing.assert_array_equal(_positions(gamma_run), poses[:, :3, 3])


def test_a_linear_camera_with_a_drifting_exposure_gives_gamma_one(tmp_path: Path) -> None:
    root = tmp_path / "linear"
    config = SynthConfig(
        frames=60, width=320, height=240, scene="room", seed=1, vignette=0.3, exposure_stops=0.5
    )
    synthesize(root, config)
    s = run_odometry(root, photometric=False, online_vignette=True).summary
    assert s["response"]["source"] == "online", s["response"]
    assert s["response"]["gamma"] == pytest.approx(1.0, abs=0.05)  # measured 1.008
    assert s["vignette"]["estimate"]["corner_factor"] == pytest.approx(0.7, abs=0.02)


@pytest.mark.parametrize("case", ["constant", "none"])
def test_unobservable_exposures_change_nothing(
    render: Path, constant_exposure: Path, tmp_path: Path, case: str
) -> None:
    if case == "none":  # the mild camera without exposures in times.txt
        root = tmp_path / case
        config = DegradeConfig(320, 240, seed=1, camera="mild", report_exposure=False)
        degrade_sequence(render, root, config)
        want = "no exposures"
    else:
        root = constant_exposure
        want = "vary too little"
    with_response = run_odometry(root, photometric=False, online_vignette=True)
    report = with_response.summary["response"]
    assert report["source"] == "none" and report["gamma"] is None, report
    assert want in report["reason"], report
    assert with_response.summary["vignette"]["domain"] == "recorded"
    without = run_odometry(root, photometric=False, online_vignette=True, online_response=False)
    np.testing.assert_array_equal(_positions(with_response), _positions(without))
    assert with_response.summary["vignette"] == without.summary["vignette"]


def test_the_written_estimate_round_trips_through_the_data_layer(
    gamma_camera: Path, gamma_run: object, tmp_path: Path
) -> None:
    estimate: ResponseEstimate = gamma_run.response  # type: ignore[attr-defined]
    path = tmp_path / "pcalib.txt"
    write_response_estimate(path, estimate)
    np.testing.assert_allclose(read_pcalib(path), estimate.inverse_response(), rtol=1e-6, atol=1e-4)
    # A folder given the estimate as its pcalib.txt reads it and applies it.
    copy = tmp_path / "with_estimate"
    shutil.copytree(gamma_camera, copy)
    shutil.copy(path, copy / "pcalib.txt")
    (copy / "vignette.png").unlink()
    seq = Sequence(copy)
    lut = seq.photometric.inverse_response
    assert lut is not None
    np.testing.assert_allclose(seq.rectified(3), seq.rectifier.rectify(lut[seq.frame(3)]))
    with pytest.raises(ValueError, match="no response estimate"):
        write_response_estimate(tmp_path / "x.txt", fit_gamma_response(np.zeros(3), None))
    assert not (tmp_path / "x.txt").exists()


def test_srvo_vo_writes_the_response_and_the_linear_vignette(
    gamma_camera: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, pcalib, png = tmp_path / "traj.txt", tmp_path / "pcalib.txt", tmp_path / "v.png"
    args = ["vo", str(gamma_camera), "--out", str(out), "--no-photometric", "--json"]
    assert main([*args, "--response-out", str(pcalib), "--vignette-out", str(png)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["response"]["source"] == "online"
    gamma = summary["response"]["gamma"]
    np.testing.assert_allclose(
        read_pcalib(pcalib), 255 * (np.arange(256) / 255) ** gamma, rtol=1e-5, atol=1e-4
    )
    truth = Sequence(gamma_camera).photometric.vignette  # the true, linear-domain vignette
    assert truth is not None
    assert float(np.abs(read_vignette(png) - truth).max()) < 0.04


def test_srvo_vo_writes_the_applied_response_not_an_unapplied_refinement(
    gamma_camera: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Never a third pass: the refined gamma is reported, the first one stays applied, and
    # the pcalib.txt and vignette.png written describe the frames tracked, linearised with it.
    monkeypatch.setattr("srvo.response.RESTART_TOLERANCE", math.inf)
    out, pcalib, png = tmp_path / "traj.txt", tmp_path / "pcalib.txt", tmp_path / "v.png"
    args = ["vo", str(gamma_camera), "--out", str(out), "--no-photometric", "--json"]
    assert main([*args, "--response-out", str(pcalib), "--vignette-out", str(png)]) == 0
    summary = json.loads(capsys.readouterr().out)
    report = summary["response"]
    assert report["passes"] == 2 and report["applied_gamma"] == report["first_gamma"], report
    assert abs(report["gamma"] - report["applied_gamma"]) > 0.05, report
    np.testing.assert_allclose(
        read_pcalib(pcalib),
        255 * (np.arange(256) / 255) ** report["applied_gamma"],
        rtol=1e-5,
        atol=1e-4,
    )
    # The vignette written is the run's, raised to the applied gamma (its corner pixel is at
    # r just under 1; raised to the refined gamma it would be 0.02 darker).
    corner = summary["vignette"]["estimate"]["corner_factor"]
    assert float(read_vignette(png)[0, 0]) == pytest.approx(corner, abs=0.005)


def test_srvo_vo_refuses_to_write_an_unobservable_response(
    constant_exposure: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, pcalib = tmp_path / "traj.txt", tmp_path / "pcalib.txt"
    args = ["vo", str(constant_exposure), "--out", str(out), "--no-photometric"]
    assert main([*args, "--response-out", str(pcalib)]) == 1
    err = capsys.readouterr().err
    assert "no response estimate to write: the exposures vary too little" in err, err
    assert not out.exists() and not pcalib.exists()


def test_srvo_vo_refuses_to_write_a_response_it_did_not_apply(
    gamma_camera: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # No replay: the estimate is only reported, the frames tracked were never linearised.
    out, pcalib = tmp_path / "traj.txt", tmp_path / "pcalib.txt"
    args = ["vo", str(gamma_camera), "--out", str(out), "--no-photometric"]
    assert main([*args, "--vignette-replay-frames", "0", "--response-out", str(pcalib)]) == 1
    err = capsys.readouterr().err
    assert "no response estimate to write" in err and "too late" in err, err
    assert not out.exists() and not pcalib.exists()


def test_an_unobservable_refit_keeps_the_first_estimate_and_says_why() -> None:
    online = OnlineVignette(64, 48, np.eye(3))
    online.estimate = VignetteEstimate((-0.1, 0.0, 0.0), 0, 0, 0, 0.0)
    online.converged_at = 19
    first = ResponseEstimate(1.7, slope=1 / 1.7, slope_stderr=0.01, frames=30)
    online.response = online.first_response = first
    assert online.linearize() is not None and online.refining
    report = response_summary(False, online, passes=2)
    assert "did not converge" in report["refit_reason"], report  # the replay ended first
    # The refit's frames: reported exposures that no longer vary.
    online._exposure_fits = [(np.arange(30), np.zeros(30))]
    online._exposures_ms = dict.fromkeys(range(30), 10.0)
    assert online._refined(29) is False
    report = response_summary(False, online, passes=2)
    assert report["refined_at_frame"] == 29
    assert report["gamma"] == report["first_gamma"] == report["applied_gamma"] == 1.7, report
    assert "vary too little" in report["refit_reason"], report


def test_the_pipeline_estimates_the_response_as_srvo_vo_does(
    gamma_camera: Path, gamma_run: object
) -> None:
    from srvo.pipeline import run

    streamed = run(gamma_camera, photometric=False, online_vignette=True, queue_size=2)
    assert streamed.summary["response"] == gamma_run.summary["response"]  # type: ignore[attr-defined]
    assert streamed.summary["vignette"] == gamma_run.summary["vignette"]  # type: ignore[attr-defined]
    np.testing.assert_array_equal(streamed.trajectory.positions, _positions(gamma_run))
