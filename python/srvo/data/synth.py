"""``srvo synth``: render a synthetic sequence with exact ground truth.

The renderer (compiled, see ``crates/srvo-synth``) ray-casts a seeded box scene with textures
from real photographs; every frame's pose and z-depth are exact by construction. Optional camera
effects are applied here in irradiance: exposure changes (reported in ``times.txt``), vignetting
(written as ``vignette.png``, with a linear ``pcalib.txt``) and motion blur (the mean of renders
at sub-frame instants spread over the exposure time; pose and depth are those of the frame's
timestamp, the middle of the exposure).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Camera, Renderer
from srvo.data.camera_file import CameraCalibration
from srvo.data.camera_path import CameraPath, PanPath, path_for_scene
from srvo.data.photometric import PhotometricCalibration
from srvo.data.scene import SCENES, build_scene
from srvo.data.sequence import SequenceWriter
from srvo.eval.trajectory import path_length
from srvo.limits import check_image_size

__all__ = ["LENSES", "SynthConfig", "SynthSummary", "make_camera", "synthesize", "vignette_map"]

logger = logging.getLogger(__name__)

LENSES = ("pinhole", "fov")
"""Lens models the renderer can image through."""

# Scene radiance is in [0, ~1]; this gain maps it to 8-bit values at the base exposure.
_RADIANCE_TO_DN = 255.0 * 1.35
# TUM monoVO's wide lens (relative FOV intrinsics of sequence_01), used for `lens="fov"`.
_TUM_WIDE_FOV = (0.349153, 0.436593, 0.493140, 0.499021, 0.933271)
# Horizontal focal length of the pinhole lens relative to the width (about 80° field of view).
_PINHOLE_FX_REL = 0.6


@dataclass(frozen=True)
class SynthConfig:
    """What to render.

    Attributes:
        frames: Number of frames.
        width: Raw image width, pixels.
        height: Raw image height, pixels.
        scene: Layout name (see :data:`srvo.data.scene.SCENES`).
        seed: Seeds the layout, textures, path and every effect.
        fps: Frame rate.
        lens: ``"pinhole"`` or ``"fov"`` (raw frames through TUM monoVO's wide FOV lens,
            rectified by ``camera.txt`` ``crop`` to half the raw size).
        speed_mps: Mean camera speed; ``None`` uses the layout's default.
        rotation_scale: Multiplies the camera's yaw, pitch and roll sway.
        exposure_ms: Base exposure time.
        exposure_stops: Amplitude, in stops, of a smooth exposure drift (0 = fixed exposure).
        vignette: Vignetting strength ``v`` of ``1 − v·r²`` (r normalised to the half-diagonal).
        blur_samples: Sub-frame renders averaged for motion blur (1 = none).
        supersample: Renders at ``supersample`` × the size and averages each
            ``supersample``² block, as a sensor integrates over its pixel (1 = one sample per
            pixel: textures mip-mapped, only geometric edges supersampled, so fine texture
            aliases; ``bench/results/vo_aliasing.md`` measures what that costs the odometry).
            The depth maps stay the z-depth along each pixel's centre ray.
        image_format: ``"png"`` or ``"jpg"``.
    """

    frames: int = 100
    width: int = 640
    height: int = 480
    scene: str = "room"
    seed: int = 0
    fps: float = 30.0
    lens: str = "pinhole"
    speed_mps: float | None = None
    rotation_scale: float = 1.0
    exposure_ms: float = 10.0
    exposure_stops: float = 0.0
    vignette: float = 0.0
    blur_samples: int = 1
    supersample: int = 1
    image_format: str = "png"

    def validate(self) -> None:
        """Raises ``ValueError`` for out-of-range settings."""
        if self.frames < 1:
            raise ValueError(f"frames must be >= 1, got {self.frames}")
        if self.width < 16 or self.height < 16:
            raise ValueError(f"size must be at least 16x16, got {self.width}x{self.height}")
        if self.scene not in SCENES:
            raise ValueError(f"unknown scene {self.scene!r}: expected one of {', '.join(SCENES)}")
        if self.lens not in LENSES:
            raise ValueError(f"unknown lens {self.lens!r}: expected one of {', '.join(LENSES)}")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be positive and finite, got {self.fps}")
        if not (math.isfinite(self.exposure_ms) and self.exposure_ms > 0):
            raise ValueError(f"exposure_ms must be positive and finite, got {self.exposure_ms}")
        if not 0.0 <= self.exposure_stops <= 10.0:
            raise ValueError(f"exposure_stops must be in [0, 10], got {self.exposure_stops}")
        if self.speed_mps is not None and not 0.0 < self.speed_mps <= 100.0:
            raise ValueError(f"speed_mps must be in (0, 100], got {self.speed_mps}")
        if self.frames > 100_000:
            raise ValueError(f"frames must be <= 100000, got {self.frames}")
        check_image_size(self.width, self.height, "synth size")
        if self.exposure_ms >= 1000.0 / self.fps:
            raise ValueError(f"exposure {self.exposure_ms} ms does not fit a {self.fps} fps frame")
        if not 0.0 <= self.vignette < 1.0:
            raise ValueError(f"vignette must be in [0, 1), got {self.vignette}")
        if not self.rotation_scale >= 0:
            raise ValueError(f"rotation_scale must be >= 0, got {self.rotation_scale}")
        if self.blur_samples < 1:
            raise ValueError(f"blur_samples must be >= 1, got {self.blur_samples}")
        if not 1 <= self.supersample <= 8:
            raise ValueError(f"supersample must be in [1, 8], got {self.supersample}")
        check_image_size(
            self.width * self.supersample, self.height * self.supersample, "supersampled size"
        )


@dataclass(frozen=True)
class SynthSummary:
    """What :func:`synthesize` wrote."""

    path: Path
    frames: int
    width: int
    height: int
    scene: str
    seconds: float
    path_length_m: float
    mean_depth_m: float

    def __str__(self) -> str:
        fps = self.frames / self.seconds if self.seconds > 0 else float("inf")
        return (
            f"{self.path}: {self.frames} frames {self.width}x{self.height} of '{self.scene}', "
            f"camera path {self.path_length_m:.2f} m, mean depth {self.mean_depth_m:.2f} m, "
            f"rendered in {self.seconds:.2f} s ({fps:.1f} frames/s)"
        )


def make_camera(lens: str, width: int, height: int) -> CameraCalibration:
    """The raw camera and rectification of a synthetic sequence."""
    if lens == "pinhole":
        f = _PINHOLE_FX_REL * width
        cam = Camera(width, height, f, f, (width - 1) / 2, (height - 1) / 2)
        return CameraCalibration(cam, "none", width, height)
    fx, fy, cx, cy, omega = _TUM_WIDE_FOV
    cam = Camera(
        width,
        height,
        fx * width,
        fy * height,
        cx * width - 0.5,
        cy * height - 0.5,
        distortion="fov",
        params=[omega],
    )
    return CameraCalibration(cam, "crop", width // 2, height // 2)


def vignette_map(width: int, height: int, strength: float) -> NDArray[np.float32]:
    """``1 − v·r²`` with ``r`` the distance from the image centre over the half-diagonal."""
    u = (np.arange(width) - (width - 1) / 2) / (0.5 * math.hypot(width, height))
    v = (np.arange(height) - (height - 1) / 2) / (0.5 * math.hypot(width, height))
    r2 = u[None, :] ** 2 + v[:, None] ** 2
    result: NDArray[np.float32] = (1.0 - strength * r2).astype(np.float32)
    return result


def _exposure_ms(cfg: SynthConfig, t: float, phase: float) -> float:
    drift = cfg.exposure_stops * math.sin(2 * math.pi * t / 6.0 + phase)
    return float(cfg.exposure_ms * 2.0**drift)


def synthesize(
    out: str | Path,
    config: SynthConfig,
    *,
    overwrite: bool = False,
    camera_path: CameraPath | PanPath | None = None,
) -> SynthSummary:
    """Renders ``config`` into the sequence folder ``out``.

    The folder appears complete or not at all (see :mod:`srvo.outputs`).

    ``camera_path`` replaces the scene's seeded path (``speed_mps`` and ``rotation_scale`` are
    then unused); ``synth.json`` records it under ``"camera_path"``.

    Raises:
        ValueError: Invalid settings.
        OutputExistsError: ``out`` exists and ``overwrite`` is false.
        UnsafeOutputError: ``out`` is a file or a folder srvo did not write.
    """
    config.validate()
    start = time.perf_counter()
    times = np.arange(config.frames, dtype=np.float64) / config.fps
    path_probe = None
    corridor_length = 30.0
    if config.scene == "corridor":
        speed = config.speed_mps or 0.8
        corridor_length = max(30.0, speed * times[-1] + 6.0)
    scene_spec = build_scene(config.scene, config.seed, corridor_length=corridor_length)
    path: CameraPath | PanPath = camera_path or path_for_scene(
        scene_spec, config.seed, speed_mps=config.speed_mps, rotation_scale=config.rotation_scale
    )
    path_probe = path
    scene = scene_spec.compile()
    calibration = make_camera(config.lens, config.width, config.height)
    renderer = Renderer(calibration.camera)
    n = config.supersample
    # The same lens at n× the size (the pixel-centre rule: both make_camera intrinsics scale
    # exactly): radiance is rendered there and averaged down; depth comes from `renderer`.
    fine = (
        renderer
        if n == 1
        else Renderer(make_camera(config.lens, n * config.width, n * config.height).camera)
    )
    vignette = (
        vignette_map(config.width, config.height, config.vignette) if config.vignette > 0 else None
    )
    photometric = None
    if vignette is not None or config.exposure_stops > 0:
        photometric = PhotometricCalibration(np.arange(256, dtype=np.float32), vignette)
    phase = float(np.random.default_rng([config.seed, 11]).uniform(0, 2 * math.pi))
    depth_sum, depth_count = 0.0, 0
    with SequenceWriter(
        out,
        calibration,
        photometric=photometric,
        overwrite=overwrite,
        image_format=config.image_format,
    ) as writer:
        for t in times:
            pose = path.world_from_camera(float(t))
            radiance, depth = renderer.render(scene, pose)
            if n > 1 and config.blur_samples == 1:  # with blur, the sub-frames replace it
                radiance = _box_reduce(fine.render(scene, pose)[0], n)
            exposure = _exposure_ms(config, float(t), phase)
            if config.blur_samples > 1:
                offsets = (np.arange(config.blur_samples) + 0.5) / config.blur_samples - 0.5
                sub = [
                    _box_reduce(
                        fine.render(
                            scene, path.world_from_camera(float(t) + o * exposure / 1000.0)
                        )[0],
                        n,
                    )
                    for o in offsets
                ]
                radiance = np.mean(sub, axis=0, dtype=np.float32)
            irradiance = radiance * (exposure / config.exposure_ms)
            if vignette is not None:
                irradiance = irradiance * vignette
            image = np.clip(np.rint(irradiance * _RADIANCE_TO_DN), 0, 255).astype(np.uint8)
            finite = depth[np.isfinite(depth)]
            depth_sum += float(finite.sum())
            depth_count += finite.size
            writer.add(
                image,
                float(t),
                exposure_ms=exposure if config.exposure_stops > 0 else config.exposure_ms,
                depth=depth,
                world_from_camera=pose,
            )
        writer.path("synth.json").write_text(_config_json(config, camera_path) + "\n")
    seconds = time.perf_counter() - start
    summary = SynthSummary(
        Path(out),
        config.frames,
        config.width,
        config.height,
        config.scene,
        seconds,
        path_length(path_probe.poses(times)[:, :3, 3]),
        depth_sum / max(depth_count, 1),
    )
    logger.info("%s", summary)
    return summary


def _box_reduce(image: NDArray[np.float32], n: int) -> NDArray[np.float32]:
    """The mean of every ``n``×``n`` block (``n`` = 1: the image itself)."""
    if n == 1:
        return image
    h, w = image.shape[0] // n, image.shape[1] // n
    reduced: NDArray[np.float32] = (
        image[: h * n, : w * n].reshape(h, n, w, n).mean(axis=(1, 3), dtype=np.float64)
    ).astype(np.float32)
    return reduced


def _config_json(config: SynthConfig, camera_path: CameraPath | PanPath | None = None) -> str:
    import json

    record: dict[str, object] = asdict(config)
    if config.supersample == 1:  # the default renders' bytes stay as they were
        del record["supersample"]
    if camera_path is not None:  # only then: the default renders' bytes stay as they were
        record["camera_path"] = {"type": type(camera_path).__name__, **asdict(camera_path)}
    return json.dumps(record, indent=2, sort_keys=True)
