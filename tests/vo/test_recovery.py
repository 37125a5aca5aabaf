"""Loss and recovery on a rendered sequence with 20 black frames in the middle.

320×240, 80 frames of the room at about 1 m/s (a 1.34 m path); frames 30–49 are written
black. The black frames must be reported lost; afterwards the run must resume, re-tracked
into its map (the default recovery budget of 30 frames) or in a new segment (a budget of 5),
with the errors the tests state.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from srvo._srvo import Odometry
from srvo.data import Sequence, SynthConfig, synthesize
from srvo.eval import path_length, read_segments, segmented_ate, segments_path
from srvo.vo import run_odometry, trajectory_from_matrices

FRAMES = 80
BLACK = range(30, 50)


@pytest.fixture(scope="module")
def blackout(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("recovery") / "room"
    synthesize(root, SynthConfig(frames=FRAMES, width=320, height=240, scene="room", seed=1))
    for i in BLACK:
        path = root / "images" / f"{i:05d}.png"
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert image is not None
        assert cv2.imwrite(str(path), np.zeros_like(image))
    return root


def test_black_frames_are_lost_and_tracking_resumes_in_the_same_segment(blackout: Path) -> None:
    run = run_odometry(blackout)
    s = run.summary
    assert run.statuses[30:50] == ["lost"] * 20, run.statuses
    assert run.statuses[:30] == ["tracking"] * 30
    assert run.statuses[50:] == ["tracking"] * 30  # re-tracked at once after the gap
    assert s["lost"] == 20
    assert s["segments"] == 1
    assert s["completeness"] == pytest.approx(60 / 80)
    # Measured 0.76 mm over the 60 tracked frames (0.057 % of the 1.34 m path) and at most
    # 2.6 mm on the frames after the gap; a re-track into a wrong basin gave 12 mm / 55 mm.
    assert s["ate_percent_of_length"] < 0.2, s
    seq = Sequence(blackout)
    result = segmented_ate(seq.groundtruth, run.trajectory, run.segments)
    after = result.per_segment[0].timestamps_secs >= 50 / 30 - 1e-6
    assert after.sum() == 30
    assert result.per_segment[0].errors[after].max() < 0.008


def test_past_the_recovery_budget_a_new_segment_starts(blackout: Path) -> None:
    seq = Sequence(blackout)
    odometry = Odometry(seq.rectifier.output, {"recovery_frames": 5})
    exposures = seq.exposures_ms
    assert exposures is not None
    results = [
        odometry.track(seq.rectified(i), float(seq.timestamps_secs[i]), float(exposures[i]))
        for i in range(FRAMES)
    ]
    assert [r.status for r in results[30:35]] == ["lost"] * 5
    assert all(r.loss_reason == "not_tracked" for r in results[30:36])
    # The sixth lost frame gives the map up: a new initialisation in segment 1.
    assert results[35].status == "initializing"
    assert [r.segment for r in results] == [0] * 35 + [1] * 45
    final = odometry.statuses()
    assert final[50:] == ["tracking"] * 30  # the new map, its first frames backfilled
    assert all(np.isfinite(r.pose).all() for r in results)
    _, stamps, poses = odometry.trajectory()
    segments = odometry.trajectory_segments()
    result = segmented_ate(seq.groundtruth, trajectory_from_matrices(stamps, poses), segments)
    assert set(result.per_segment) == {0, 1}
    assert result.frames_per_segment == {0: 30, 1: 30}
    # Each segment on its own scale; measured 0.32 mm and 0.73 mm RMSE.
    for segment in (0, 1):
        part = result.per_segment[segment]
        assert part.rmse < 0.002 * path_length(part.gt_positions) + 1e-3, segment


def test_srvo_vo_reports_lost_frames_and_segments_the_same_on_any_thread_count(
    blackout: Path, tmp_path: Path
) -> None:
    outputs = []
    for threads in (1, 2):
        out = tmp_path / f"traj_{threads}.txt"
        env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
        cmd = [sys.executable, "-m", "srvo", "vo", str(blackout), "--out", str(out), "--json"]
        done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
        summary = json.loads(done.stdout)
        assert summary["lost"] == 20
        assert summary["segments"] == 1
        sidecar = segments_path(out)
        stamps, segments = read_segments(sidecar)
        rows = [line for line in out.read_text().splitlines() if not line.startswith("#")]
        assert len(rows) == len(stamps) == summary["tracked"]
        assert all(len(row.split()) == 8 for row in rows)  # the TUM file stays plain
        np.testing.assert_allclose(stamps, [float(row.split()[0]) for row in rows], atol=1e-9)
        assert set(segments.tolist()) == {0}
        outputs.append((out.read_bytes(), sidecar.read_bytes()))
    assert outputs[0] == outputs[1]
