"""``srvo convert``: any readable layout written as a TUM monoVO folder (what DSO reads).

Frames are written as 8-bit grey PNGs in time order with ``times.txt`` (``id timestamp``),
``camera.txt`` and the camera-to-world ground truth as ``groundtruth.txt``. DSO reads every model
of ``camera.txt`` except the two OpenCV ones (``PlumbBob``, ``Rational``); for those, pass
``rectify=True`` (``--rectify``) to write the frames already rectified to the pinhole output.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srvo.data.camera_file import CameraCalibration
from srvo.data.layouts import copy_groundtruth
from srvo.data.sequence import Sequence, SequenceWriter

__all__ = ["ConvertSummary", "convert_sequence"]


@dataclass(frozen=True)
class ConvertSummary:
    """What :func:`convert_sequence` wrote."""

    path: Path
    source_layout: str
    frames: int
    distortion: str
    groundtruth_poses: int
    seconds: float

    def __str__(self) -> str:
        return (
            f"{self.path}: {self.frames} frames from {self.source_layout} as TUM monoVO "
            f"(camera {self.distortion}, {self.groundtruth_poses} ground-truth poses) "
            f"in {self.seconds:.2f} s"
        )


def convert_sequence(
    seq: Sequence, out: str | Path, *, rectify: bool = False, overwrite: bool = False
) -> ConvertSummary:
    """Writes ``seq`` as a TUM monoVO folder ``out``.

    Args:
        seq: An open sequence of any layout (see :func:`srvo.data.open_sequence`).
        out: The folder to create.
        rectify: Write frames rectified to the pinhole output (camera ``Pinhole``, output
            ``none``) instead of the raw frames and their distorted camera.
        overwrite: Replace an existing ``out``.

    Raises:
        FileExistsError: ``out`` exists and ``overwrite`` is false.
        SequenceFormatError: A frame is unreadable or does not match the camera.
    """
    start = time.perf_counter()
    calibration = seq.calibration
    if rectify:
        out_cam = seq.rectifier.output
        calibration = CameraCalibration(out_cam, "none", out_cam.width, out_cam.height)
    # Rectified frames no longer match a raw-size vignette, so only raw copies keep it.
    photometric = None if rectify else seq.photometric
    exposures = seq.exposures_ms
    with SequenceWriter(
        out, calibration, photometric=photometric, overwrite=overwrite, inputs=[seq.root]
    ) as writer:
        for i in range(len(seq)):
            frame = seq.frame(i)
            if rectify:
                rectified = seq.rectified(i, photometric=False)
                frame = np.clip(np.rint(rectified), 0, 255).astype(np.uint8)
            exposure = None if exposures is None else float(exposures[i])
            writer.add(frame, float(seq.timestamps_secs[i]), exposure_ms=exposure)
        copy_groundtruth(seq, writer.staging)  # inside the atomic output
    gt = seq.groundtruth
    return ConvertSummary(
        Path(out),
        seq.layout,
        len(seq),
        calibration.camera.distortion,
        0 if gt is None else len(gt),
        time.perf_counter() - start,
    )
