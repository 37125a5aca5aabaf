"""A sequence folder in the TUM monoVO layout, read lazily, and its writer.

```
SEQ/
  images/ or images.zip   frames, sorted by name (png/jpg, grey or colour)
  times.txt               id timestamp_secs [exposure_ms], one line per frame
  camera.txt              raw camera and rectified output (see srvo.data.camera_file)
  pcalib.txt              optional inverse response
  vignette.png            optional vignette at the raw size
  groundtruth.txt         optional TUM trajectory (camera-to-world), or
  groundtruthSync.txt     optional, one TUM row per frame, NaN rows where there is none
  depth/00000.npy         optional float32 z-depth per frame (synthetic sequences)
```
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from functools import cached_property
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Rectifier
from srvo.data.camera_file import CameraCalibration, read_camera_file, write_camera_file
from srvo.data.images import ImageSource
from srvo.data.photometric import (
    PhotometricCalibration,
    read_pcalib,
    read_vignette,
    write_pcalib,
    write_vignette,
)
from srvo.data.times import FrameTimes, read_times, write_times
from srvo.errors import SequenceFormatError
from srvo.eval.align import quaternions_xyzw_from_rotation_matrices
from srvo.eval.trajectory import (
    GroundTruthSync,
    Trajectory,
    read_groundtruth_sync,
    read_tum,
    write_tum,
)
from srvo.outputs import AtomicDir

__all__ = ["Sequence", "SequenceWriter", "source_frame_name", "trajectory_from_poses"]

_MAX_FRAMES = 100_000  # 5-digit frame names keep name order == frame order


def trajectory_from_poses(
    timestamps_secs: NDArray[np.float64], world_from_camera: NDArray[np.float64]
) -> Trajectory:
    """A :class:`Trajectory` from ``(n, 4, 4)`` camera-to-world matrices."""
    poses = np.asarray(world_from_camera, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"expected (n, 4, 4) poses, got {poses.shape}")
    quats = quaternions_xyzw_from_rotation_matrices(poses[:, :3, :3])
    return Trajectory(timestamps_secs, poses[:, :3, 3], quats)


class Sequence:
    """One sequence folder, validated on open, frames decoded on demand.

    Args:
        root: The sequence folder.

    Raises:
        FileNotFoundError: ``root``, the images, ``times.txt`` or ``camera.txt`` is missing.
        SequenceFormatError: A file is malformed or the files disagree (frame count, sizes).

    Examples:
        >>> seq = Sequence("out/room")          # doctest: +SKIP
        >>> raw = seq.frame(0)                  # uint8 (H, W), raw camera
        >>> img = seq.rectified(0)              # float32, pinhole output, photometrically corrected
    """

    layout: str = "tum-mono"
    """The folder layout read (see :func:`srvo.data.open_sequence`)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"sequence folder not found: {self.root}")
        self.images = ImageSource(self.root)
        self.calibration: CameraCalibration = read_camera_file(self.root / "camera.txt")
        times_path = self.root / "times.txt"
        self.times: FrameTimes = read_times(times_path)
        if len(self.times) != len(self.images):
            raise SequenceFormatError(
                times_path,
                f"{len(self.times)} timestamps for {len(self.images)} images "
                f"in {self.images.location}",
            )
        self.photometric = PhotometricCalibration(
            read_pcalib(self.root / "pcalib.txt") if (self.root / "pcalib.txt").exists() else None,
            read_vignette(self.root / "vignette.png")
            if (self.root / "vignette.png").exists()
            else None,
        )
        cam = self.calibration.camera
        vig = self.photometric.vignette
        if vig is not None and vig.shape != (cam.height, cam.width):
            raise SequenceFormatError(
                self.root / "vignette.png",
                f"vignette is {vig.shape[1]}x{vig.shape[0]}, "
                f"camera.txt says {cam.width}x{cam.height}",
            )
        self.groundtruth_sync: GroundTruthSync | None = None
        self.groundtruth: Trajectory | None = None
        sync_path, tum_path = self.root / "groundtruthSync.txt", self.root / "groundtruth.txt"
        if sync_path.exists():
            self.groundtruth_sync = read_groundtruth_sync(sync_path)
            if len(self.groundtruth_sync.all_timestamps_secs) != len(self.images):
                raise SequenceFormatError(
                    sync_path,
                    f"{len(self.groundtruth_sync.all_timestamps_secs)} rows "
                    f"for {len(self.images)} images",
                )
            self.groundtruth = self.groundtruth_sync.trajectory
        elif tum_path.exists():
            self.groundtruth = read_tum(tum_path)

    @classmethod
    def from_parts(
        cls,
        root: str | Path,
        *,
        layout: str,
        images: ImageSource,
        calibration: CameraCalibration,
        times: FrameTimes,
        groundtruth: Trajectory | None = None,
    ) -> Sequence:
        """A sequence assembled by a reader of another layout (:mod:`srvo.data.layouts`).

        Raises:
            SequenceFormatError: The timestamps and images disagree in number.
        """
        if len(times) != len(images):
            raise SequenceFormatError(
                root, f"{len(times)} timestamps for {len(images)} images in {images.location}"
            )
        seq = cls.__new__(cls)
        seq.root = Path(root)
        seq.layout = layout
        seq.images = images
        seq.calibration = calibration
        seq.times = times
        seq.photometric = PhotometricCalibration(None, None)
        seq.groundtruth_sync = None
        seq.groundtruth = groundtruth
        return seq

    def __len__(self) -> int:
        return len(self.images)

    def __iter__(self) -> Iterator[NDArray[np.uint8]]:
        for i in range(len(self)):
            yield self.frame(i)

    @property
    def timestamps_secs(self) -> NDArray[np.float64]:
        """Frame timestamps, seconds."""
        return self.times.timestamps_secs

    @property
    def exposures_ms(self) -> NDArray[np.float64] | None:
        """Frame exposure times in milliseconds, when the sequence reports them."""
        return self.times.exposures_ms

    @cached_property
    def rectifier(self) -> Rectifier:
        """The rectification to the pinhole output (built once, on first use)."""
        return self.calibration.rectifier()

    def frame(self, index: int) -> NDArray[np.uint8]:
        """The raw 8-bit grey frame ``index``.

        Raises:
            IndexError: No such frame.
            SequenceFormatError: The image is unreadable or its size differs from ``camera.txt``.
        """
        image = self.images.read(index)
        cam = self.calibration.camera
        if image.shape != (cam.height, cam.width):
            raise SequenceFormatError(
                self.images.path_of(index),
                f"image is {image.shape[1]}x{image.shape[0]}, "
                f"camera.txt says {cam.width}x{cam.height}",
            )
        return image

    def rectified(
        self,
        index: int,
        *,
        photometric: bool = True,
        calibration: PhotometricCalibration | None = None,
    ) -> NDArray[np.float32]:
        """Frame ``index`` rectified to the pinhole output (float32, 0 outside the raw image),
        photometrically corrected first unless ``photometric=False``; with ``calibration``,
        corrected by it instead of the folder's (e.g. an estimated response)."""
        raw = self.frame(index)
        if calibration is not None:
            image = calibration.correct(raw)
        else:
            image = self.photometric.correct(raw) if photometric else raw.astype(np.float32)
        result: NDArray[np.float32] = self.rectifier.rectify(image)
        return result

    def depth(self, index: int) -> NDArray[np.float32] | None:
        """The z-depth map of frame ``index`` (metres) if the sequence has one."""
        path = self.root / "depth" / f"{index:05d}.npy"
        if not path.exists():
            return None
        depth = np.load(path, allow_pickle=False)
        cam = self.calibration.camera
        if depth.shape != (cam.height, cam.width) or depth.dtype != np.float32:
            raise SequenceFormatError(
                path,
                f"expected ({cam.height}, {cam.width}) float32 depth, "
                f"got {depth.dtype} {depth.shape}",
            )
        return np.asarray(depth, dtype=np.float32)

    def close(self) -> None:
        """Releases open archives."""
        self.images.close()


def source_frame_name(seq: Sequence, index: int) -> str | None:
    """The image name (without suffix) a copy of ``seq`` keeps for frame ``index``: a TUM
    monoVO source's own name; ``None`` (the 5-digit index) for other layouts, whose names
    (timestamps with decimals) do not sort naturally."""
    if getattr(seq, "layout", "tum-mono") != "tum-mono":
        return None
    return Path(seq.images.names[index]).stem


class SequenceWriter:
    """Writes a sequence folder frame by frame, atomically (see :mod:`srvo.outputs`).

    Everything goes into a hidden temporary sibling of ``root`` (:attr:`staging`); :meth:`close`
    (a clean exit of the ``with`` block) writes the per-sequence files and renames it into
    place, an exception discards it. Extra files belong in :meth:`path` before closing.

    Args:
        root: The folder to create.
        calibration: Raw camera and rectification, written as ``camera.txt``.
        photometric: Optional inverse response / vignette to write.
        overwrite: Replace an existing folder srvo wrote instead of refusing.
        image_format: ``"png"`` (lossless) or ``"jpg"``.
        inputs: What the command reads; ``root`` must not be, contain or be inside any of them.

    Raises:
        OutputExistsError: ``root`` exists and ``overwrite`` is false.
        UnsafeOutputError: ``root`` overlaps an input, is a file, or is a folder srvo did not
            write.
    """

    def __init__(
        self,
        root: str | Path,
        calibration: CameraCalibration,
        *,
        photometric: PhotometricCalibration | None = None,
        overwrite: bool = False,
        image_format: str = "png",
        inputs: Iterable[str | Path] = (),
    ) -> None:
        if image_format not in ("png", "jpg"):
            raise ValueError(f"image_format must be 'png' or 'jpg', got {image_format!r}")
        self.root = Path(root)
        self._output = AtomicDir(root, kind="sequence", inputs=inputs, overwrite=overwrite)
        self.staging = self._output.staging
        self.calibration = calibration
        self.image_format = image_format
        (self.staging / "images").mkdir(parents=True)
        write_camera_file(self.staging / "camera.txt", calibration)
        if photometric is not None:
            if photometric.inverse_response is not None:
                write_pcalib(self.staging / "pcalib.txt", photometric.inverse_response)
            if photometric.vignette is not None:
                write_vignette(self.staging / "vignette.png", photometric.vignette)
        self._stamps: list[float] = []
        self._ids: list[int] = []
        self._names: list[str] = []
        self._exposures: list[float | None] = []
        self._poses: list[NDArray[np.float64] | None] = []

    def path(self, name: str) -> Path:
        """Where the extra file ``name`` goes (inside the staging folder until closed)."""
        return self.staging / name

    def add(
        self,
        image: NDArray[np.uint8],
        timestamp_secs: float,
        *,
        exposure_ms: float | None = None,
        depth: NDArray[np.float32] | None = None,
        world_from_camera: NDArray[np.float64] | None = None,
        frame_id: int | None = None,
        name: str | None = None,
    ) -> None:
        """Appends one frame (raw 8-bit grey at the camera size).

        ``frame_id`` (default: the frame's index) is written to ``times.txt``; ``name`` (default:
        the 5-digit index) is the image's file name without suffix, so a copy keeps the input's
        names and ids.
        """
        cam = self.calibration.camera
        if image.dtype != np.uint8 or image.shape != (cam.height, cam.width):
            raise ValueError(
                f"expected ({cam.height}, {cam.width}) uint8 frame, got {image.dtype} {image.shape}"
            )
        index = len(self._stamps)
        if index >= _MAX_FRAMES:
            raise ValueError(f"a sequence holds at most {_MAX_FRAMES} frames")
        if self._stamps and not timestamp_secs > self._stamps[-1]:
            raise ValueError(f"timestamps must increase: {timestamp_secs} after {self._stamps[-1]}")
        if not math.isfinite(timestamp_secs):
            raise ValueError(f"frame {index}: timestamp must be finite, got {timestamp_secs}")
        stem = f"{index:05d}" if name is None else name
        if stem in self._names or "/" in stem or stem in ("", ".", ".."):
            raise ValueError(f"frame {index}: bad or repeated image name {stem!r}")
        file = self.staging / "images" / f"{stem}.{self.image_format}"
        if not cv2.imwrite(str(file), image):
            raise OSError(f"could not write {file}")
        if depth is not None:
            if depth.shape != image.shape:
                raise ValueError(f"depth {depth.shape} does not match the frame {image.shape}")
            (self.staging / "depth").mkdir(exist_ok=True)
            np.save(
                self.staging / "depth" / f"{index:05d}.npy", np.asarray(depth, dtype=np.float32)
            )
        self._names.append(stem)
        self._ids.append(index if frame_id is None else int(frame_id))
        self._stamps.append(float(timestamp_secs))
        self._exposures.append(exposure_ms)
        self._poses.append(
            None if world_from_camera is None else np.asarray(world_from_camera, dtype=np.float64)
        )

    def __len__(self) -> int:
        return len(self._stamps)

    def close(self) -> None:
        """Writes ``times.txt`` and, if every frame had a pose, ``groundtruth.txt``, then moves
        the sequence into place."""
        if self._output.done:
            return
        n = len(self._stamps)
        exposures = None
        if n and all(e is not None for e in self._exposures):
            exposures = np.asarray(self._exposures, dtype=np.float64)
        stamps = np.asarray(self._stamps, dtype=np.float64)
        write_times(
            self.staging / "times.txt",
            FrameTimes(np.asarray(self._ids, np.int64), stamps, exposures),
        )
        poses = self._poses
        if n and all(p is not None for p in poses):
            stacked = np.stack([p for p in poses if p is not None])
            write_tum(self.staging / "groundtruth.txt", trajectory_from_poses(stamps, stacked))
        self._output.commit()

    def abort(self) -> None:
        """Discards everything written so far (``root`` is left as it was)."""
        self._output.abort()

    def __enter__(self) -> SequenceWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
