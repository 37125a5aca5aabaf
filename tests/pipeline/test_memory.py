"""``srvo run`` keeps memory flat on long sequences (the pipeline issue: a 3000-frame run's peak
RSS at most a 300-frame run's plus 10 %), and the map's points are kept only when asked for.

Each run is a fresh process, so its peak RSS (``ru_maxrss``) is its own. Measured when this
test was written (AMD EPYC, 160×120 room): 89.7 MiB at 300 frames, 95.2 at 3000 (+6 %); with
every marginalised point kept, as before ``keep_map_points``, 102.8 (+15 %).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from srvo import Odometry
from srvo.data.sequence import Sequence
from srvo.data.synth import SynthConfig, synthesize
from srvo.machine import cli_peak_rss


def _peak_mib(sequence: Path, out: Path, frames: int) -> tuple[dict[str, object], float]:
    flags = ["--max-frames", str(frames), "--size", "160x120", "--json", "--no-plot"]
    text, mib = cli_peak_rss(["run", str(sequence), "--out", str(out), *flags])
    return json.loads(text)["run"], mib


@pytest.fixture(scope="module")
def long_render(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3000-frame 160x120 room (about 9 s to render)."""
    out = tmp_path_factory.mktemp("long") / "room"
    synthesize(out, SynthConfig(frames=3000, width=160, height=120, scene="room", seed=1))
    return out


def test_a_3000_frame_run_peaks_within_10_percent_of_a_300_frame_run(
    long_render: Path, tmp_path: Path
) -> None:
    short, short_mib = _peak_mib(long_render, tmp_path / "short", 300)
    long, long_mib = _peak_mib(long_render, tmp_path / "long", 3000)
    assert short["tracked"] == 300 and long["tracked"] == 3000
    assert long_mib <= 1.10 * short_mib, (short_mib, long_mib)


def test_map_points_are_kept_only_when_asked_and_do_not_change_the_trajectory(
    long_render: Path,
) -> None:
    seq = Sequence(long_render)
    camera = seq.rectifier.output
    runs = {}
    for keep in (True, False):
        odometry = Odometry(camera, {"preset": "default", "keep_map_points": keep})
        result = None
        for i in range(150):
            result = odometry.track(seq.rectified(i), float(seq.timestamps_secs[i]))
        assert result is not None
        runs[keep] = (odometry.trajectory()[2], len(odometry.points()), result.active_points)
    np.testing.assert_array_equal(runs[True][0], runs[False][0])
    (_, kept, active), (_, window_only, active_off) = runs[True], runs[False]
    assert active == active_off
    assert window_only <= active_off < kept  # without the map: the window's active points only
