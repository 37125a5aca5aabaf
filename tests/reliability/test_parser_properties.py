"""Property tests of the file parsers: any bytes give a value or srvo's own error, never a crash.

The ``check_*`` functions are shared with the coverage-guided campaign in
``fuzz/python/fuzz_parsers.py`` (run by hand for 10 minutes; results in bench/results/fuzz.md).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from srvo.data.camera_file import read_camera_file
from srvo.data.images import natural_sort
from srvo.data.photometric import read_pcalib
from srvo.data.times import read_times
from srvo.errors import SrvoError
from srvo.eval import Trajectory, read_tum, write_tum
from srvo.eval.trajectory import QUATERNION_UNIT_TOLERANCE, read_groundtruth_sync

_SETTINGS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

# Tokens that make the parsers' interesting paths likely: numbers, specials, keywords.
_TOKENS = st.sampled_from(
    [
        "0",
        "1",
        "-1",
        "0.5",
        "1e308",
        "-0",
        "nan",
        "inf",
        "#",
        ",",
        "\t",
        "Pinhole",
        "FOV",
        "RadTan",
        "crop",
        "full",
        "none",
        "640",
        "480",
        "100000",
        "1.0000001",
        "2",
        "x",
        "\n",
    ]
)
_TEXT = st.one_of(
    st.lists(_TOKENS, max_size=80).map(" ".join),
    st.text(max_size=300),
)


def _parse(parser: object, text: str | bytes, name: str) -> object:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        if isinstance(text, str):
            path.write_text(text, encoding="utf-8", errors="surrogatepass")
        else:
            path.write_bytes(text)
        caught: Exception | None = None
        try:
            return parser(path)  # type: ignore[operator]
        except SrvoError as error:  # srvo's own, naming the file
            caught = error
        assert isinstance(caught, ValueError), repr(caught)
        assert str(path) in str(caught), str(caught)
        return None


def check_read_tum(text: str | bytes) -> None:
    """A parsed trajectory has strictly increasing stamps and unit quaternions."""
    traj = _parse(read_tum, text, "traj.txt")
    if traj is not None:
        assert isinstance(traj, Trajectory)
        assert np.all(np.diff(traj.timestamps_secs) > 0)
        assert np.allclose(np.linalg.norm(traj.quaternions_xyzw, axis=1), 1.0)


def check_read_groundtruth_sync(text: str | bytes) -> None:
    _parse(read_groundtruth_sync, text, "groundtruthSync.txt")


def check_read_times(text: str | bytes) -> None:
    times = _parse(read_times, text, "times.txt")
    if times is not None:
        assert np.all(np.diff(times.timestamps_secs) > 0)  # type: ignore[attr-defined]


def check_read_camera_file(text: str | bytes) -> None:
    cal = _parse(read_camera_file, text, "camera.txt")
    if cal is not None:
        cam = cal.camera  # type: ignore[attr-defined]
        assert 1 <= cam.width <= 16384 and 1 <= cam.height <= 16384
        assert cam.cx >= -0.5 and cam.cy >= -0.5


def check_read_pcalib(text: str | bytes) -> None:
    _parse(read_pcalib, text, "pcalib.txt")


CHECKS = {
    "read_tum": check_read_tum,
    "read_groundtruth_sync": check_read_groundtruth_sync,
    "read_times": check_read_times,
    "read_camera_file": check_read_camera_file,
    "read_pcalib": check_read_pcalib,
}


@pytest.mark.parametrize("name", list(CHECKS))
def test_parser_never_crashes(name: str) -> None:
    check = CHECKS[name]

    @_SETTINGS
    @given(text=st.one_of(_TEXT, st.binary(max_size=200)))
    def run(text: str | bytes) -> None:
        check(text)

    run()


@_SETTINGS
@given(
    n=st.integers(1, 30),
    seed=st.integers(0, 2**32 - 1),
)
def test_tum_round_trip(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    stamps = np.cumsum(rng.uniform(1e-3, 1.0, n)) + rng.uniform(0, 2e9)
    quats = rng.normal(size=(n, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    traj = Trajectory(stamps, rng.normal(size=(n, 3)) * 100, quats)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.txt"
        write_tum(path, traj)
        back = read_tum(path)
    np.testing.assert_allclose(back.timestamps_secs, traj.timestamps_secs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.positions, traj.positions, atol=1e-8)
    dots = np.abs(np.sum(back.quaternions_xyzw * traj.quaternions_xyzw, axis=1))
    assert np.all(dots > 1 - 1e-8)


@_SETTINGS
@given(st.lists(st.integers(0, 10**6), min_size=1, max_size=40, unique=True))
def test_natural_sort_orders_numbers(numbers: list[int]) -> None:
    names = [f"{k}.png" for k in numbers]
    assert natural_sort(reversed(names)) == [f"{k}.png" for k in sorted(numbers)]


def test_unit_tolerance_is_documented() -> None:
    assert 0 < QUATERNION_UNIT_TOLERANCE < 0.01
