"""``srvo.pipeline.run`` and ``srvo run``: equal to the step-by-step commands, outputs, errors.

The odometry is deterministic, so a streamed run must give exactly the poses of the same frames
fed one by one (``srvo vo``), and on-the-fly degradation / SR exactly those of the written
``srvo degrade`` / ``srvo sr`` folders.
"""

from __future__ import annotations

import csv
import json
import logging
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from srvo.cli import main
from srvo.data.degrade import plan_resize
from srvo.data.sequence import Sequence
from srvo.errors import OutputExistsError
from srvo.eval import ate, read_segments, read_tum, segmented_ate
from srvo.pipeline import (
    FRAME_COLUMNS,
    FrameSource,
    PreparedFrame,
    RawFrame,
    run,
    trajectory_metrics,
)
from srvo.pipeline.cli import format_summary
from srvo.sr.infer import ModelLoadError
from srvo.sr.sequence import super_resolve_sequence
from srvo.vo import run_odometry

from .conftest import BLACK, DEGRADE


def _same_poses(a: object, b: object) -> None:
    assert len(a) == len(b) > 0  # type: ignore[arg-type]
    np.testing.assert_array_equal(a.timestamps_secs, b.timestamps_secs)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(a.positions, b.positions)  # type: ignore[attr-defined]


def test_streamed_run_equals_srvo_vo(render: Path) -> None:
    result = run(render, queue_size=1)
    reference = run_odometry(render)
    _same_poses(result.trajectory, reference.trajectory)
    assert [r.status for r in result.rows] == reference.statuses
    assert all(r.queue_depth <= 1 for r in result.rows)


def test_outputs(render: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = run(render, out, queue_size=2)
    assert sorted(p.name for p in out.iterdir()) == [
        ".srvo-output",
        "frames.csv",
        "metrics.json",
        "run.json",
        "trajectory.png",
        "trajectory.segments.txt",
        "trajectory.txt",
    ]
    with (out / "frames.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == FRAME_COLUMNS
    assert [int(r["index"]) for r in rows] == list(range(12))
    assert all(int(r["queue_depth"]) <= 2 for r in rows)
    assert {r["status"] for r in rows} <= {"initializing", "tracking", "lost"}
    assert {r["segment"] for r in rows} == {"0"}
    assert all(r["loss_reason"] == "" for r in rows if r["status"] != "lost")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["gt_frames"] == 12
    assert metrics["estimated_frames"] == len(result.trajectory)
    assert metrics["completeness"] == pytest.approx(len(result.trajectory) / 12)
    assert metrics["segments"] == 1 and metrics["ate_scope"] == "whole run"
    # One segment: the per-segment score is the plain Sim(3) ATE of the whole run.
    assert metrics["ate_sim3"]["rmse"] == pytest.approx(metrics["ate_rmse_m"], rel=1e-12)
    assert metrics["ate_longest_segment_m"] == pytest.approx(metrics["ate_rmse_m"], rel=1e-12)
    assert metrics["ate_paper"]["rmse"] >= metrics["ate_sim3"]["rmse"] - 1e-12  # Sim(3) is LSQ
    assert "trans" in metrics["rpe"]
    summary = json.loads((out / "run.json").read_text())
    assert summary["frames"] == 12
    assert summary["tracked"] + summary["initializing"] + summary["lost"] == 12
    assert summary["fps_end_to_end"] > 0
    # The end-to-end rate cannot beat the odometry alone (wall clock covers it).
    assert summary["fps_end_to_end"] <= summary["fps_odometry"] * 1.001
    lines = (out / "trajectory.txt").read_text().splitlines()
    assert lines[0].startswith("# timestamp") and len(lines) == 1 + len(result.trajectory)
    stamps, segments = read_segments(out / "trajectory.segments.txt")
    np.testing.assert_allclose(stamps, result.trajectory.timestamps_secs, atol=1e-9)
    assert segments.tolist() == [0] * len(result.trajectory)


def test_sr_run_equals_srvo_sr_then_vo(degraded: Path, tmp_path: Path) -> None:
    upsampled = tmp_path / "up"
    super_resolve_sequence(degraded, upsampled, method="median_bicubic", size=(176, 132))
    reference = run_odometry(upsampled)
    result = run(degraded, sr="median_bicubic", size=(176, 132))
    _same_poses(result.trajectory, reference.trajectory)
    assert result.summary["odometry_size"] == [176, 132]
    assert result.summary["fps_sr"] > 0


def test_sr_intrinsics_follow_the_resize_rule(degraded: Path) -> None:
    source = FrameSource(degraded, sr="bicubic", size=(176, 132))
    try:
        raw = Sequence(degraded).calibration.camera
        expected = plan_resize(raw.width, raw.height, 176, 132, "stretch").camera(raw)
        assert source.calibration.camera == expected
        assert source.calibration.camera.cx == pytest.approx((raw.cx + 0.5) * 2 - 0.5)
        assert source.prepare(0).image.shape == (132, 176)
    finally:
        source.close()


def test_on_the_fly_degradation_equals_the_degraded_folder(render: Path, degraded: Path) -> None:
    on_the_fly = run(
        render,
        sr="bicubic",
        size=(176, 132),
        degrade=(DEGRADE.width, DEGRADE.height),
        noise=DEGRADE.noise,
        camera=DEGRADE.camera,
        seed=DEGRADE.seed,
    )
    written = run(degraded, sr="bicubic", size=(176, 132))
    _same_poses(on_the_fly.trajectory, written.trajectory)
    assert on_the_fly.summary["degrade"]["width"] == 88


def test_no_groundtruth_skips_metrics_with_a_warning(
    render: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    seq = tmp_path / "nogt"
    shutil.copytree(render, seq)
    (seq / "groundtruth.txt").unlink()
    with caplog.at_level(logging.WARNING):
        result = run(seq, tmp_path / "out")
    assert result.metrics is None
    assert "no ground truth" in caplog.text
    assert not (tmp_path / "out" / "metrics.json").exists()
    assert (tmp_path / "out" / "trajectory.txt").is_file()
    assert (tmp_path / "out" / "trajectory.png").is_file()


def test_corrupt_model_fails_before_any_output(degraded: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelLoadError, match=r"bad\.onnx"):
        run(degraded, tmp_path / "out", sr="onnx", model=bad, size=(176, 132))
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.onnx"]  # no staging left behind


def test_model_that_cannot_serve_the_size_fails_early(degraded: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no shipped 'fast' model for 88x66"):
        run(degraded, tmp_path / "out", sr="fast", size=(176, 132))
    assert not (tmp_path / "out").exists()


def test_producer_error_reaches_the_caller_and_leaves_nothing(render: Path, tmp_path: Path) -> None:
    seq = tmp_path / "broken"
    shutil.copytree(render, seq)
    (seq / "images" / "00007.png").write_bytes(b"garbage")
    with pytest.raises(Exception, match="00007"):
        run(seq, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_existing_output_is_refused(render: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(OutputExistsError):
        run(render, out)
    assert (out / "keep.txt").read_text() == "mine"


def test_cli(render: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    assert main(["run", str(render), "--out", str(out), "--max-frames", "11", "--no-plot"]) == 0
    text = capsys.readouterr().out
    assert "fps (wall clock): end to end" in text and "ATE RMSE" in text
    assert not (out / "trajectory.png").exists()
    assert json.loads((out / "metrics.json").read_text())["gt_frames"] == 11
    assert main(["run", str(render), "--out", str(out)]) == 1
    assert "exists (use --overwrite" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "missing"), "--out", str(tmp_path / "o2")]) == 1
    assert "not found" in capsys.readouterr().err


def test_a_run_that_never_initialises_is_a_failed_run(render: Path) -> None:
    result = run(render, max_frames=4)
    assert len(result.trajectory) == 0
    assert result.metrics is not None
    assert result.metrics["failed"] and result.metrics["completeness"] == 0.0
    assert "did not initialise" in result.metrics["error"]


def test_a_run_that_restarts_is_scored_per_segment(
    blackout: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import srvo._srvo as engine

    real = engine.Odometry
    # A recovery budget of 3 frames: the 8 black frames make the engine give its map up.
    monkeypatch.setattr(
        engine, "Odometry", lambda camera, preset: real(camera, {"recovery_frames": 3})
    )
    out = tmp_path / "run"
    result = run(blackout, out)
    with (out / "frames.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    statuses = [r["status"] for r in rows]
    assert statuses[:12] == ["tracking"] * 12
    assert statuses[12:15] == ["lost"] * 3  # the budget, then a new initialisation
    assert statuses.count("lost") == 3
    assert {r["loss_reason"] for r in rows[12:15]} == {"not_tracked"}
    # The frame that gives the map up says why, and starts segment 1 initialising.
    assert (rows[15]["status"], rows[15]["loss_reason"]) == ("initializing", "not_tracked")
    assert all(r["loss_reason"] == "" for r in rows[16:])
    frame_segments = [int(r["segment"]) for r in rows]
    assert frame_segments == [0] * 15 + [1] * 25
    # The sidecar: one row per trajectory row, black and lost frames have none.
    trajectory = read_tum(out / "trajectory.txt")
    stamps, segments = read_segments(out / "trajectory.segments.txt")
    np.testing.assert_array_equal(stamps, trajectory.timestamps_secs)
    assert segments.tolist() == [0] * 12 + [1] * 20
    assert not set(np.rint(stamps * 30).astype(int)) & set(BLACK)
    np.testing.assert_array_equal(result.segments, segments)
    metrics = json.loads((out / "metrics.json").read_text())
    summary = json.loads((out / "run.json").read_text())
    assert summary["segments"] == metrics["segments"] == 2
    assert summary["longest_segment_frames"] == metrics["longest_segment_frames"] == 20
    assert metrics["ate_scope"] == "longest segment (1)"
    assert metrics["completeness"] == pytest.approx(32 / 40)
    gt = Sequence(blackout).groundtruth
    assert gt is not None
    expected = segmented_ate(gt, result.trajectory, segments, min_completeness=0.0)
    assert metrics["ate_rmse_m"] == pytest.approx(expected.pooled_rmse, rel=1e-9)
    assert metrics["ate_longest_segment_m"] == pytest.approx(expected.longest_rmse, rel=1e-9)
    assert metrics["ate_sim3"]["rmse"] == pytest.approx(expected.longest_rmse, rel=1e-9)
    assert set(metrics["ate_per_segment_m"]) == {"0", "1"}
    # One Sim(3) over both segments (two scales) would charge the run for a scale it never
    # claimed; the per-segment score does not.
    whole = ate(gt, result.trajectory, align_method="sim3", min_completeness=0.0).rmse
    assert whole > 2 * metrics["ate_rmse_m"], (whole, metrics["ate_rmse_m"])
    assert metrics["failed"]  # 80 % complete: below the 90 % threshold
    lines = format_summary(summary, metrics)
    assert "3 lost" in lines[0] and "2 segments" in lines[0]
    assert "Sim(3) per segment" in lines[2]
    assert lines[3].startswith("  longest segment (20 frames): ")


def test_segments_must_match_the_estimate(render: Path) -> None:
    result = run(render)
    assert result.groundtruth is not None
    with pytest.raises(ValueError, match="segment ids for"):
        trajectory_metrics(result.groundtruth, result.trajectory, segments=[0, 0])


# Frame-parallel SR (``sr_workers``): the fast model serves x11/5, so the render recorded at
# 80x60 on the fly comes back to its 176x132.
_FAST: dict[str, Any] = {
    "sr": "fast",
    "size": (176, 132),
    "degrade": (80, 60),
    "noise": 0.004,
    "seed": 3,
}


def _sr_threads_alive() -> list[str]:
    import threading

    return [t.name for t in threading.enumerate() if t.name.startswith("srvo-sr")]


def test_sr_workers_give_the_bytes_of_one_worker(render: Path) -> None:
    one = run(render, **_FAST)
    two = run(render, **_FAST, sr_workers=2, queue_size=3)
    _same_poses(one.trajectory, two.trajectory)
    assert [(r.index, r.status, r.points) for r in one.rows] == [
        (r.index, r.status, r.points) for r in two.rows
    ]
    assert two.summary["sr_workers"] == 2 and one.summary["sr_workers"] == 1
    assert two.summary["sr_backend"] == one.summary["sr_backend"] is not None
    # ceil(3 / 2) = 2 frames per worker's queue
    assert all(r.queue_depth <= 4 for r in two.rows)
    assert not _sr_threads_alive()


def test_each_sr_worker_has_its_own_session_and_its_own_frames(render: Path) -> None:
    from srvo._srvo import Odometry
    from srvo.data.degrade import DegradeConfig
    from srvo.pipeline import stream_frames

    source = FrameSource(
        render, sr="fast", size=(176, 132), degrade=DegradeConfig(80, 60), sr_workers=2
    )
    try:
        sessions = [r.model_for(source.input_size).session for r in source.resolvers]
        assert len({id(s) for s in sessions}) == 2  # never one infer request for two threads
        assert len({s.backend for s in sessions}) == 1
        # The same SR bytes from either session.
        for i in (0, 5):
            raw = source.read(i)
            a, b = (source.finish(raw, worker=k).image for k in (0, 1))
            np.testing.assert_array_equal(a, b)
        with pytest.raises(ValueError, match=r"worker must be in \[0, 2\), got 2"):
            source.finish(source.read(0), worker=2)
        calls: list[tuple[str, int, int]] = []
        finish = source.finish

        def spy(frame: RawFrame, *, worker: int = 0) -> PreparedFrame:
            import threading

            calls.append((threading.current_thread().name, worker, frame.index))
            return finish(frame, worker=worker)

        reads: list[int] = []
        reading = [0]
        read = source.read

        def spy_read(i: int) -> RawFrame:
            import time

            reading[0] += 1
            assert reading[0] == 1, "two reads at once"
            time.sleep(0.002)  # long enough for another worker to try
            reads.append(i)
            reading[0] -= 1
            return read(i)

        source.finish = spy  # type: ignore[method-assign]
        source.read = spy_read  # type: ignore[method-assign]
        rows, times = stream_frames(source, Odometry(source.camera, "default"), queue_size=2)
        assert [r.index for r in rows] == list(range(12))
        assert reads == list(range(12))  # one at a time, in frame order
        assert sorted(calls, key=lambda c: c[2]) == [
            (f"srvo-sr-{i % 2}", i % 2, i) for i in range(12)
        ]
        assert times.producer_secs > 0
        with pytest.raises(ValueError, match="between 1 and the source's 2 SR session"):
            stream_frames(source, Odometry(source.camera, "default"), sr_workers=3)
    finally:
        source.close()
    assert not _sr_threads_alive()


def test_an_sr_worker_error_reaches_the_caller_after_the_frames_before_it(render: Path) -> None:
    from srvo._srvo import Odometry
    from srvo.pipeline import stream_frames

    source = FrameSource(render, sr="bicubic", size=(176, 132), sr_workers=2)
    try:
        finish = source.finish

        def failing(frame: RawFrame, *, worker: int = 0) -> PreparedFrame:
            if frame.index == 5:
                raise RuntimeError(f"SR failed on worker {worker}")
            return finish(frame, worker=worker)

        source.finish = failing  # type: ignore[method-assign]
        tracked: list[int] = []
        with pytest.raises(RuntimeError, match="SR failed on worker 1"):
            stream_frames(
                source,
                Odometry(source.camera, "default"),
                on_row=lambda row: tracked.append(row.index),
            )
        assert tracked == [0, 1, 2, 3, 4]  # in order, then the error, as with one producer
    finally:
        source.close()
    assert not _sr_threads_alive()


def test_an_early_stop_joins_every_sr_worker(render: Path) -> None:
    from srvo._srvo import Odometry
    from srvo.pipeline import stream_frames

    class ConvergesAtFrame2:
        """Stands in for an OnlineVignette that converges on frame 2."""

        def add(self, index: int, image: object, exposure_ms: float | None = None) -> None:
            pass

        def correct(self, image: object) -> object:
            return image

        def update(self, odometry: object, index: int) -> bool:
            return index == 2

    source = FrameSource(render, sr_workers=3)
    try:
        rows, times = stream_frames(
            source,
            Odometry(source.camera, "default"),
            queue_size=1,
            online_vignette=ConvergesAtFrame2(),
            replay_before=6,
        )
    finally:
        source.close()
    assert times.stopped_at == 2 and [r.index for r in rows] == [0, 1, 2]
    assert not _sr_threads_alive()


@pytest.mark.parametrize("workers", [2, 3])
def test_a_read_error_with_sr_workers_leaves_nothing(
    render: Path, tmp_path: Path, workers: int
) -> None:
    seq = tmp_path / "broken"
    shutil.copytree(render, seq)
    (seq / "images" / "00007.png").write_bytes(b"garbage")
    with pytest.raises(Exception, match="00007"):
        run(seq, tmp_path / "out", sr="bicubic", size=(176, 132), sr_workers=workers)
    assert not (tmp_path / "out").exists()
    assert not _sr_threads_alive()


def test_sr_workers_below_one_are_refused(
    render: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(ValueError, match="sr_workers must be at least 1, got 0"):
        run(render, tmp_path / "out", sr="bicubic", size=(176, 132), sr_workers=0)
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match="sr_workers must be at least 1, got -1"):
        FrameSource(render, sr_workers=-1)
    with pytest.raises(SystemExit) as exit_info:
        main(["run", str(render), "--out", str(tmp_path / "cli"), "--sr-workers", "0"])
    assert exit_info.value.code == 2
    assert "--sr-workers: 0 is out of range" in capsys.readouterr().err
    assert not (tmp_path / "cli").exists()


def test_a_named_sr_backend_and_precision_are_what_runs(render: Path) -> None:
    from srvo.sr.backends import available_backends

    short = {**_FAST, "max_frames": 6}
    ort = run(render, **short, sr_backend="onnxruntime")
    assert ort.summary["sr_backend"] == "onnxruntime"
    assert ort.summary["sr_precision"] == "int8"  # "auto": the shipped int8 file
    fp32 = run(render, **short, sr_backend="onnxruntime", sr_precision="fp32")
    assert fp32.summary["sr_precision"] == "fp32"
    if "openvino" in available_backends():
        ov = run(render, **short, sr_backend="openvino", sr_precision="fp32")
        assert (ov.summary["sr_backend"], ov.summary["sr_precision"]) == ("openvino", "fp32")
    none = run(render, max_frames=6)
    assert none.summary["sr_backend"] is None and none.summary["sr_precision"] is None


def test_srvo_run_refuses_an_unknown_sr_backend(render: Path, tmp_path: Path) -> None:
    from srvo.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["run", str(render), "--out", str(tmp_path / "x"), "--sr", "fast",
              "--sr-backend", "tensorrt"])  # fmt: skip
    assert exit_info.value.code == 2
    assert not (tmp_path / "x").exists()
