"""Sequence folders: write → read round trips, lazy reads, and inconsistent folders."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration
from srvo.data.photometric import PhotometricCalibration
from srvo.data.sequence import Sequence, SequenceWriter
from srvo.errors import SequenceFormatError, UnsafeOutputError


def make(
    tmp_path: Path, rng: np.random.Generator, n: int = 5
) -> tuple[Path, list[np.ndarray], np.ndarray]:
    cam = Camera(32, 24, 30.0, 30.0, 15.5, 11.5)
    frames = [rng.integers(0, 256, (24, 32), dtype=np.uint8) for _ in range(n)]
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, 3] = rng.normal(size=(n, 3))
    vignette = np.linspace(0.5, 1.0, 24 * 32, dtype=np.float32).reshape(24, 32)
    response = np.linspace(0, 255, 256, dtype=np.float32) ** 1.0
    root = tmp_path / "seq"
    photometric = PhotometricCalibration(response, vignette)
    with SequenceWriter(root, CameraCalibration(cam, "none", 32, 24), photometric=photometric) as w:
        for i, f in enumerate(frames):
            w.add(
                f,
                0.05 * i,
                exposure_ms=5.0 + i,
                depth=np.full((24, 32), 2.0, np.float32),
                world_from_camera=poses[i],
            )
    return root, frames, poses


def test_write_read_round_trip(tmp_path: Path, rng: np.random.Generator) -> None:
    root, frames, poses = make(tmp_path, rng)
    seq = Sequence(root)
    assert len(seq) == 5
    for i, f in enumerate(frames):
        assert np.array_equal(seq.frame(i), f)
    assert np.array_equal(seq.timestamps_secs, 0.05 * np.arange(5))
    assert seq.exposures_ms is not None and np.array_equal(seq.exposures_ms, 5.0 + np.arange(5))
    assert seq.groundtruth is not None
    assert np.abs(seq.groundtruth.positions - poses[:, :3, 3]).max() < 1e-9
    depth = seq.depth(2)
    assert depth is not None and np.all(depth == 2.0)
    assert seq.photometric.vignette is not None
    assert (
        np.abs(seq.photometric.vignette - np.linspace(0.5, 1.0, 768).reshape(24, 32)).max() < 1e-4
    )
    corrected = seq.rectified(0)
    assert corrected == pytest.approx(frames[0] / seq.photometric.vignette, rel=1e-5)


def test_writer_refuses_existing_folders_and_bad_frames(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    root, _, _ = make(tmp_path, rng)
    cal = Sequence(root).calibration
    with pytest.raises(FileExistsError, match="overwrite=True"):
        SequenceWriter(root, cal)
    # Without srvo's marker (a folder srvo did not write), overwrite must not delete it.
    (root / ".srvo-output").unlink()
    with pytest.raises(UnsafeOutputError, match="not written by srvo"):
        SequenceWriter(root, cal, overwrite=True)
    assert (root / "times.txt").is_file()
    w = SequenceWriter(tmp_path / "fresh", cal)
    with pytest.raises(ValueError, match=r"expected \(24, 32\) uint8 frame"):
        w.add(np.zeros((24, 31), np.uint8), 0.0)
    w.add(np.zeros((24, 32), np.uint8), 1.0)
    with pytest.raises(ValueError, match="timestamps must increase"):
        w.add(np.zeros((24, 32), np.uint8), 0.5)


def test_times_count_must_match_images(tmp_path: Path, rng: np.random.Generator) -> None:
    root, _, _ = make(tmp_path, rng)
    (root / "images" / "00004.png").unlink()
    with pytest.raises(SequenceFormatError, match=r"times\.txt: 5 timestamps for 4 images"):
        Sequence(root)


def test_image_size_must_match_camera(tmp_path: Path, rng: np.random.Generator) -> None:
    root, _, _ = make(tmp_path, rng)
    cv2.imwrite(str(root / "images" / "00003.png"), np.zeros((24, 30), np.uint8))
    seq = Sequence(root)  # frames are read lazily, so the bad one only fails when read
    seq.frame(2)
    with pytest.raises(
        SequenceFormatError, match=r"00003\.png: image is 30x24, camera\.txt says 32x24"
    ):
        seq.frame(3)


def test_missing_files(tmp_path: Path, rng: np.random.Generator) -> None:
    with pytest.raises(FileNotFoundError, match="sequence folder not found"):
        Sequence(tmp_path / "nope")
    root, _, _ = make(tmp_path, rng)
    for name in ("times.txt", "camera.txt"):
        broken = tmp_path / f"no_{name}"
        shutil.copytree(root, broken)
        (broken / name).unlink()
        with pytest.raises(FileNotFoundError, match=name):
            Sequence(broken)


def test_groundtruth_sync_rows_must_match(tmp_path: Path, rng: np.random.Generator) -> None:
    root, _, _ = make(tmp_path, rng)
    rows = ["0.0 0 0 0 0 0 0 1", "0.05 NaN NaN NaN NaN NaN NaN NaN", "0.1 1 0 0 0 0 0 1"]
    (root / "groundtruthSync.txt").write_text("\n".join(rows) + "\n")
    with pytest.raises(SequenceFormatError, match="3 rows for 5 images"):
        Sequence(root)
    rows += ["0.15 NaN NaN NaN NaN NaN NaN NaN", "0.2 2 0 0 0 0 0 1"]
    (root / "groundtruthSync.txt").write_text("\n".join(rows) + "\n")
    seq = Sequence(root)
    assert seq.groundtruth is not None and len(seq.groundtruth) == 3
