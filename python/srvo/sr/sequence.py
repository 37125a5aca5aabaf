"""``srvo sr``: a sequence with every frame super-resolved (no torch).

The output is a sequence folder like the input: frames at the target size, the camera scaled
by the pixel-centre rule (``cx' = (cx + 0.5)·s − 0.5``, via :func:`srvo.data.degrade.
plan_resize`), rectified-output size scaled the same way, and times, exposures, ground truth and
photometric calibration (vignette resampled) carried over.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srvo._srvo import Camera
from srvo.data.camera_file import CameraCalibration
from srvo.data.degrade import plan_resize
from srvo.data.layouts import copy_groundtruth
from srvo.data.photometric import PhotometricCalibration
from srvo.data.sequence import Sequence, SequenceWriter, source_frame_name
from srvo.outputs import check_output
from srvo.sr.infer import SuperResolver

__all__ = ["SrSummary", "super_resolve_sequence"]


@dataclass(frozen=True)
class SrSummary:
    """What :func:`super_resolve_sequence` wrote."""

    path: Path
    frames: int
    width: int
    height: int
    method: str
    ms_per_frame: float

    def __str__(self) -> str:
        return (
            f"{self.path}: {self.frames} frames {self.width}x{self.height} by {self.method!r}, "
            f"{self.ms_per_frame:.1f} ms per frame"
        )


def _calibration(cal: CameraCalibration, width: int, height: int) -> CameraCalibration:
    cam = cal.camera
    plan = plan_resize(cam.width, cam.height, width, height, "stretch")
    camera = plan.camera(cam)
    if cal.output == "none":
        return CameraCalibration(camera, "none", width, height)
    sx, sy = width / cam.width, height / cam.height
    out_w = max(1, round(cal.output_width * sx))
    out_h = max(1, round(cal.output_height * sy))
    output = cal.output
    if isinstance(output, Camera):
        output = output.scaled(out_w / output.width, out_h / output.height, out_w, out_h)
    return CameraCalibration(camera, output, out_w, out_h)


def super_resolve_sequence(
    source: str | Path | Sequence,
    out: str | Path,
    *,
    method: str = "paper",
    size: tuple[int, int] = (704, 528),
    model: str | Path | None = None,
    threads: int = 1,
    spinning: bool = False,
    overwrite: bool = False,
    backend: str = "auto",
    precision: str = "auto",
) -> SrSummary:
    """Writes ``source`` super-resolved to ``size`` as a new sequence ``out``.

    ``source`` is a TUM monoVO folder or an open sequence of any layout
    (:func:`srvo.data.open_sequence`). The folder appears complete or not at all (see
    :mod:`srvo.outputs`); frame ids (and a TUM monoVO source's frame names) are the source's.

    Raises:
        FileNotFoundError: ``source`` or the model is missing.
        OutputExistsError: ``out`` exists and ``overwrite`` is false.
        UnsafeOutputError: ``out`` is, contains or is inside ``source``, or is not srvo's.
        ValueError: Bad method, model or sizes.
    """
    source_root = source.root if isinstance(source, Sequence) else Path(source)
    check_output(out, inputs=[source_root], overwrite=overwrite)  # before reading anything
    resolver = SuperResolver(
        method,
        size=size,
        model=model,
        threads=threads,
        spinning=spinning,
        backend=backend,
        precision=precision,
    )
    seq = source if isinstance(source, Sequence) else Sequence(source)
    try:
        cam = seq.calibration.camera
        plan = plan_resize(cam.width, cam.height, *size, "stretch")
        vignette = seq.photometric.vignette
        if vignette is not None:
            vignette = np.clip(plan.apply(vignette), 1e-6, None)
            vignette = (vignette / vignette.max()).astype(np.float32)
        photometric = PhotometricCalibration(seq.photometric.inverse_response, vignette)
        exposures = seq.exposures_ms
        spent = 0.0
        with SequenceWriter(
            out,
            _calibration(seq.calibration, *size),
            photometric=photometric,
            overwrite=overwrite,
            inputs=[seq.root] + ([Path(model)] if model is not None else []),
        ) as writer:
            for i in range(len(seq)):
                frame = seq.frame(i)
                t0 = time.perf_counter()
                image = resolver(frame)
                spent += time.perf_counter() - t0
                writer.add(
                    image,
                    float(seq.timestamps_secs[i]),
                    exposure_ms=None if exposures is None else float(exposures[i]),
                    frame_id=int(seq.times.ids[i]),
                    name=source_frame_name(seq, i),
                )
            copy_groundtruth(seq, writer.staging)
        n = len(seq)
    finally:
        seq.close()
    return SrSummary(Path(out), n, size[0], size[1], method, 1e3 * spent / max(n, 1))
