"""TUM trajectory reading/writing and the Trajectory container."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from srvo.eval import (
    TUM_HEADER,
    Trajectory,
    TrajectoryFormatError,
    path_length,
    read_groundtruth_sync,
    read_tum,
    write_tum,
)

REFERENCE_FILES = {
    "freiburg1_xyz-groundtruth.txt": ("aac0319a6ef4e1cd", 3000),
    "freiburg1_xyz-ORB_kf_mono.txt": ("f73ff3643d5fd38f", 32),
    "fr2_desk_groundtruth.txt": ("0d8e0119a4e9592b", 20957),
    "fr2_desk_ORB_kf_mono.txt": ("bf5550abc204be56", 157),
}
# Rows that repeat the previous timestamp (TUM's fr2/desk mocap, 4-decimal stamps): line numbers.
REPEATED_STAMPS = {"fr2_desk_groundtruth.txt": [10863]}

GOOD_ROW = "1.0 0.1 0.2 0.3 0.0 0.0 0.0 1.0"


@pytest.mark.parametrize("name", sorted(REFERENCE_FILES))
def test_reads_reference_files(trajectory_dir: Path, name: str) -> None:
    path = trajectory_dir / name
    sha_prefix, poses = REFERENCE_FILES[name]
    assert hashlib.sha256(path.read_bytes()).hexdigest().startswith(sha_prefix)
    repeated = REPEATED_STAMPS.get(name, [])
    if repeated:
        with pytest.raises(TrajectoryFormatError, match=rf":{repeated[0]}: timestamp .* increase"):
            read_tum(path)
    traj = read_tum(path, duplicate_timestamps="first")
    assert len(traj) == poses - len(repeated)
    assert np.all(np.diff(traj.timestamps_secs) > 0)
    np.testing.assert_allclose(np.linalg.norm(traj.quaternions_xyzw, axis=1), 1.0, atol=1e-12)


def test_matches_evo_reader_on_reference(trajectory_dir: Path) -> None:
    file_interface = pytest.importorskip("evo.tools.file_interface")
    path = trajectory_dir / "freiburg1_xyz-ORB_kf_mono.txt"
    ours = read_tum(path)
    theirs = file_interface.read_tum_trajectory_file(str(path))
    np.testing.assert_array_equal(ours.timestamps_secs, theirs.timestamps)
    np.testing.assert_array_equal(ours.positions, theirs.positions_xyz)
    np.testing.assert_allclose(
        ours.rotations(), np.array(theirs.poses_se3)[:, :3, :3], rtol=0.0, atol=1e-12
    )


def test_round_trip_with_evo(tmp_path: Path, pair_factory: Callable[..., Any]) -> None:
    file_interface = pytest.importorskip("evo.tools.file_interface")
    traj = pair_factory(3).est
    path = tmp_path / "est.tum"
    write_tum(path, traj)

    lines = path.read_text().splitlines()
    assert lines[0] == TUM_HEADER
    assert len(lines) == len(traj) + 1
    for line in lines[1:]:
        fields = line.split(" ")
        assert len(fields) == 8
        assert all(len(field.split(".")[1]) == 9 for field in fields)
        assert line == line.strip()

    evo_traj = file_interface.read_tum_trajectory_file(str(path))
    np.testing.assert_allclose(evo_traj.timestamps, traj.timestamps_secs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(evo_traj.positions_xyz, traj.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        np.roll(evo_traj.orientations_quat_wxyz, -1, axis=1),
        traj.quaternions_xyzw,
        rtol=0,
        atol=1e-9,
    )

    ours = read_tum(path)
    np.testing.assert_allclose(ours.timestamps_secs, traj.timestamps_secs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.positions, traj.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.quaternions_xyzw, traj.quaternions_xyzw, rtol=0, atol=2e-9)

    evo_written = tmp_path / "evo.tum"
    file_interface.write_tum_trajectory_file(str(evo_written), evo_traj)
    again = read_tum(evo_written)
    np.testing.assert_array_equal(again.positions, evo_traj.positions_xyz)


def test_reader_accepts_comments_commas_tabs_and_normalises(tmp_path: Path) -> None:
    path = tmp_path / "mixed.txt"
    path.write_text(
        "# a comment\n\n1.0,0,0,0,0,0,0,1.0004\n"
        "2.0\t1\t2\t3\t0\t0\t0.6\t0.8\n  3.0 1 1 1 0 0 0 1  \n"
    )
    traj = read_tum(path)
    np.testing.assert_array_equal(traj.timestamps_secs, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(traj.quaternions_xyzw[0], [0, 0, 0, 1])
    np.testing.assert_allclose(traj.quaternions_xyzw[1], [0, 0, 0.6, 0.8])


def test_missing_file_names_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope.tum"
    with pytest.raises(FileNotFoundError, match=r"nope\.tum"):
        read_tum(missing)


@pytest.mark.parametrize(
    ("bad_row", "message"),
    [
        ("2.0 0.1 0.2 0.3 0.0 0.0 1.0", "expected 8 entries .* got 7"),
        ("2.0 0.1 0.2 0.3 0.0 0.0 0.0 1.0 5.0", "expected 8 entries .* got 9"),
        ("2.0 0.1 zero 0.3 0.0 0.0 0.0 1.0", "expected 8 entries .* as numbers"),
        ("2.0 nan 0.2 0.3 0.0 0.0 0.0 1.0", "expected finite"),
        ("2.0 0.1 0.2 inf 0.0 0.0 0.0 1.0", "expected finite"),
        ("nan 0.1 0.2 0.3 0.0 0.0 0.0 1.0", "expected finite"),
        ("2.0 0.1 0.2 0.3 0.0 0.0 0.0 0.0", "quaternion .* norm ~0"),
    ],
)
def test_bad_rows_name_file_and_line(tmp_path: Path, bad_row: str, message: str) -> None:
    path = tmp_path / "bad.tum"
    path.write_text(f"# header\n{GOOD_ROW}\n{bad_row}\n")
    with pytest.raises(TrajectoryFormatError, match=rf"bad\.tum:3: {message}"):
        read_tum(path)


def test_empty_file_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "empty.tum"
    path.write_text(f"{TUM_HEADER}\n")
    with pytest.raises(TrajectoryFormatError, match="no poses"):
        read_tum(path)


def test_trajectory_validates_arrays() -> None:
    with pytest.raises(TrajectoryFormatError, match=r"shape \(n, 3\)"):
        Trajectory([0.0], [[0.0, 0.0]], [[0.0, 0.0, 0.0, 1.0]])
    with pytest.raises(TrajectoryFormatError, match="equal lengths"):
        Trajectory([0.0, 1.0], [[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0, 1.0]])
    with pytest.raises(TrajectoryFormatError, match="non-finite"):
        Trajectory([0.0], [[0.0, np.nan, 0.0]], [[0.0, 0.0, 0.0, 1.0]])
    with pytest.raises(TrajectoryFormatError, match="norm"):
        Trajectory([0.0], [[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0, 0.0]])
    traj = Trajectory([0.0], [[1.0, 2.0, 3.0]], [[0.0, 0.0, 0.0, 1.0]])
    assert not traj.positions.flags.writeable


def test_groundtruth_sync_drops_nan_rows(tmp_path: Path) -> None:
    path = tmp_path / "groundtruthSync.txt"
    path.write_text("0.00 0 0 0 0 0 0 1\n0.05 NaN NaN NaN NaN NaN NaN NaN\n0.10 1 0 0 0 0 0 1\n")
    sync = read_groundtruth_sync(path)
    np.testing.assert_array_equal(sync.all_timestamps_secs, [0.0, 0.05, 0.1])
    np.testing.assert_array_equal(sync.valid_rows, [0, 2])
    np.testing.assert_array_equal(sync.trajectory.positions[:, 0], [0.0, 1.0])
    with pytest.raises(TrajectoryFormatError, match=r"groundtruthSync\.txt:2"):
        read_tum(path)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("0.0 0 0 0 0 0 0 1\n0.1 NaN 0 0 0 0 0 1\n", r":2: expected finite"),
        ("0.0 NaN NaN NaN NaN NaN NaN NaN\n", "every row is NaN"),
        ("NaN NaN NaN NaN NaN NaN NaN NaN\n", r":1: expected finite"),
    ],
)
def test_groundtruth_sync_bad_rows(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "groundtruthSync.txt"
    path.write_text(content)
    with pytest.raises(TrajectoryFormatError, match=message):
        read_groundtruth_sync(path)


def test_path_length_sums_the_segments() -> None:
    assert path_length([[0, 0, 0], [3, 4, 0], [3, 4, 1]]) == 6.0
    assert path_length(np.zeros((1, 3))) == 0.0
    assert path_length(np.zeros((0, 3))) == 0.0
