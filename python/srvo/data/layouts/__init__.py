"""Readers for the folder layouts VO users already have, behind one function.

:func:`open_sequence` detects the layout of a folder (or takes it from ``format``) and returns a
:class:`~srvo.data.sequence.Sequence`: frames in time order with their real timestamps, the
camera, and ground truth as a camera-to-world :class:`~srvo.eval.Trajectory` of the image's
camera.

========== ======================================================= ============================
layout     detected by                                             reader
========== ======================================================= ============================
tum-mono   ``times.txt`` + ``camera.txt`` + ``images/`` or ``.zip`` :class:`Sequence`
tum-rgbd   ``rgb.txt``                                             :mod:`.tum_rgbd`
euroc      ``mav0/cam0/data.csv`` (or ``cam0/data.csv``)            :mod:`.euroc`
kitti      ``calib.txt`` + ``image_0/``                            :mod:`.kitti`
========== ======================================================= ============================
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from srvo.data.layouts.association import GroundTruthAssociation, associate_frames, check_overlap
from srvo.data.layouts.euroc import euroc_root, read_euroc
from srvo.data.layouts.kitti import is_kitti, read_kitti
from srvo.data.layouts.tum_rgbd import is_tum_rgbd, read_tum_rgbd
from srvo.data.sequence import Sequence
from srvo.errors import SequenceFormatError
from srvo.eval.trajectory import write_tum

__all__ = [
    "LAYOUTS",
    "GroundTruthAssociation",
    "add_layout_arguments",
    "associate_frames",
    "copy_groundtruth",
    "detect_layout",
    "open_from_args",
    "open_sequence",
]

LAYOUTS = ("tum-mono", "tum-rgbd", "euroc", "kitti")
"""The folder layouts :func:`open_sequence` reads."""


def _is_tum_mono(root: Path) -> bool:
    return (
        (root / "times.txt").is_file()
        and (root / "camera.txt").is_file()
        and ((root / "images").is_dir() or (root / "images.zip").is_file())
    )


def detect_layout(path: str | Path) -> str:
    """The layout of the folder ``path``, one of :data:`LAYOUTS`.

    Raises:
        FileNotFoundError: ``path`` is not a folder.
        SequenceFormatError: No layout matches, or several do (then pass ``format``).
    """
    root = Path(path)
    if not root.is_dir():
        raise FileNotFoundError(f"sequence folder not found: {root}")
    found = [
        name
        for name, test in (
            ("tum-mono", _is_tum_mono),
            ("tum-rgbd", is_tum_rgbd),
            ("euroc", lambda r: euroc_root(r) is not None),
            ("kitti", is_kitti),
        )
        if test(root)
    ]
    if len(found) == 1:
        return found[0]
    if not found:
        raise SequenceFormatError(
            root,
            "not a known sequence layout: expected TUM monoVO (times.txt, camera.txt, images/), "
            "TUM RGB-D (rgb.txt), EuRoC MAV (mav0/cam0/data.csv) or KITTI odometry "
            "(calib.txt, image_0/)",
        )
    raise SequenceFormatError(
        root, f"matches several layouts ({', '.join(found)}): pass --format to choose one"
    )


def open_sequence(
    path: str | Path, format: str | None = None, *, camera_file: str | Path | None = None
) -> Sequence:
    """Opens a sequence folder of any layout in :data:`LAYOUTS`.

    Args:
        path: The folder (for KITTI ``dataset/sequences/NN``; for EuRoC the folder holding
            ``mav0`` or ``mav0`` itself).
        format: Force a layout instead of detecting it.
        camera_file: A ``camera.txt`` for layouts without calibration (TUM RGB-D).

    Raises:
        FileNotFoundError: ``path`` or a required file is missing.
        SequenceFormatError: Malformed or inconsistent files (naming the file and line), an
            undetectable layout, or ground truth that does not overlap the frames in time.
        ValueError: An unknown ``format``, or ``camera_file`` for a layout with its own
            calibration.

    Examples:
        >>> seq = open_sequence("rgbd_dataset_freiburg1_xyz")  # doctest: +SKIP
        >>> seq.layout, len(seq), seq.calibration.camera.distortion  # doctest: +SKIP
        ('tum-rgbd', 798, 'plumb_bob')
    """
    layout = detect_layout(path) if format is None else format
    if layout not in LAYOUTS:
        raise ValueError(f"unknown format {layout!r}: expected one of {', '.join(LAYOUTS)}")
    if camera_file is not None and layout != "tum-rgbd":
        raise ValueError(f"a camera file applies to tum-rgbd folders, not {layout}")
    root = Path(path)
    if not root.is_dir():
        raise FileNotFoundError(f"sequence folder not found: {root}")
    if layout == "tum-rgbd":
        return read_tum_rgbd(root, camera_file=camera_file)
    if layout == "euroc":
        return read_euroc(root)
    if layout == "kitti":
        return read_kitti(root)
    seq = Sequence(root)
    if seq.groundtruth is not None:
        sync = root / "groundtruthSync.txt"
        check_overlap(
            sync if sync.exists() else root / "groundtruth.txt",
            seq.timestamps_secs,
            seq.groundtruth,
        )
    return seq


def copy_groundtruth(seq: Sequence, out: str | Path) -> None:
    """Writes ``seq``'s ground truth into the TUM monoVO folder ``out``.

    TUM monoVO sources keep their files byte for byte (``groundtruthSync.txt`` included); other
    layouts write their converted camera-to-world trajectory as ``groundtruth.txt``.
    """
    out = Path(out)
    if seq.layout == "tum-mono":
        for name in ("groundtruth.txt", "groundtruthSync.txt"):
            if (seq.root / name).exists():
                shutil.copyfile(seq.root / name, out / name)
    elif seq.groundtruth is not None:
        write_tum(out / "groundtruth.txt", seq.groundtruth)


def add_layout_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds ``--format`` and ``--camera-file`` to a command that takes ``SEQ``."""
    group = parser.add_argument_group("sequence layout")
    group.add_argument(
        "--format",
        dest="layout",
        choices=LAYOUTS,
        default=None,
        help="layout of SEQ (default: detected)",
    )
    group.add_argument(
        "--camera-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="camera.txt for a TUM RGB-D folder without one",
    )


def open_from_args(args: argparse.Namespace) -> Sequence:
    """Opens ``args.sequence`` with the options of :func:`add_layout_arguments`."""
    return open_sequence(args.sequence, args.layout, camera_file=args.camera_file)
