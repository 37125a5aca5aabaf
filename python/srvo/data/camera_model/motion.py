"""Motion blur and rolling shutter from the true image motion.

The image velocity of every pixel (px/s) comes from its rendered depth and the ground-truth
poses of the neighbouring frames (a central difference: the motion is linear over one frame
time). A pixel's content at time ``τ`` after the frame's reference instant came from
``x − τ·v(x)``; the sensor integrates that over the exposure, and with a rolling shutter each
row's exposure is shifted by ``(row − (H − 1)/2)/H · readout`` (the ground truth belongs to the
centre row). Sub-frame images are bilinear remaps of the sharp frame, one per ``≤ 1 px`` of
motion, so the blur length follows the true flow (bilinear sampling fills in between).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Camera

__all__ = ["MAX_BLUR_SAMPLES", "blur_and_shutter", "camera_rays", "image_velocity"]

MAX_BLUR_SAMPLES = 48
"""Upper bound on sub-frame remaps per frame."""
_STEP_PX = 1.0
_FAR_DEPTH = 1e4  # pixels without a surface (sky) move like points at this depth


def camera_rays(camera: Camera) -> NDArray[np.float64]:
    """Rays ``(x, y, 1)`` of every pixel, row-major ``(H·W, 3)`` (NaN where the lens has none)."""
    u, v = np.meshgrid(
        np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64)
    )
    xy = camera.normalized_from_pixel(np.stack([u.ravel(), v.ravel()], axis=1))
    return np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)


def _pixels_in(
    camera: Camera,
    other_from_camera: NDArray[np.float64],
    x: NDArray[np.float32],
    y: NDArray[np.float32],
    z: NDArray[np.float32],
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Pixels of the points ``(x, y, z)`` (camera frame, one plane each) seen from ``other``.

    Plane by plane in float32: an ``(N, 3) @ (3, 3)`` matmul goes through BLAS with a tiny inner
    dimension and is ~50× slower here; the pinhole projection stays in numpy too.
    """
    r = other_from_camera[:3, :3].astype(np.float32)
    t = other_from_camera[:3, 3].astype(np.float32)
    xo = r[0, 0] * x + r[0, 1] * y + r[0, 2] * z + t[0]
    yo = r[1, 0] * x + r[1, 1] * y + r[1, 2] * z + t[1]
    zo = r[2, 0] * x + r[2, 1] * y + r[2, 2] * z + t[2]
    if camera.distortion != "none":
        uv = camera.project(
            np.stack([xo.ravel(), yo.ravel(), zo.ravel()], axis=1).astype(np.float64)
        )
        return uv[:, 0].reshape(x.shape).astype(np.float32), uv[:, 1].reshape(x.shape).astype(
            np.float32
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = np.where(zo > 0, np.float32(1.0) / zo, np.float32(np.nan))
    return np.float32(camera.fx) * xo * inv_z + np.float32(camera.cx), np.float32(
        camera.fy
    ) * yo * inv_z + np.float32(camera.cy)


def image_velocity(
    camera: Camera,
    depth: NDArray[np.float32],
    world_from_camera: NDArray[np.float64],
    world_from_before: NDArray[np.float64],
    world_from_after: NDArray[np.float64],
    dt_secs: float,
    *,
    rays: NDArray[np.float64] | None = None,
) -> NDArray[np.float32]:
    """Per-pixel image velocity ``(H, W, 2)`` in px/s.

    Args:
        camera: The camera of ``depth``.
        depth: z-depth of the frame, metres (``inf`` where nothing is hit).
        world_from_camera: Pose of the frame (unused directly; the two neighbours bracket it).
        world_from_before: Pose at ``t − dt/2`` (or the previous frame).
        world_from_after: Pose at ``t + dt/2`` (or the next frame).
        dt_secs: Time between the two neighbouring poses.
        rays: Precomputed ``(H·W, 3)`` rays ``(x, y, 1)`` of ``camera`` (optional speed-up).
    """
    if depth.shape != (camera.height, camera.width):
        raise ValueError(
            f"depth {depth.shape} does not match the camera {camera.width}x{camera.height}"
        )
    if not dt_secs > 0:
        raise ValueError(f"dt_secs must be positive, got {dt_secs}")
    if rays is None:
        rays = camera_rays(camera)
    shape = (camera.height, camera.width)
    z = np.where(np.isfinite(depth), depth, np.float32(_FAR_DEPTH)).astype(np.float32)
    x = rays[:, 0].reshape(shape).astype(np.float32) * z
    y = rays[:, 1].reshape(shape).astype(np.float32) * z
    (u0, v0), (u1, v1) = (
        _pixels_in(camera, np.linalg.inv(pose) @ world_from_camera, x, y, z)
        for pose in (world_from_before, world_from_after)
    )
    velocity = np.empty((*shape, 2), np.float32)
    inv_dt = np.float32(1.0 / dt_secs)
    velocity[..., 0] = (u1 - u0) * inv_dt
    velocity[..., 1] = (v1 - v0) * inv_dt
    velocity[~np.isfinite(velocity)] = 0.0
    return velocity


def blur_and_shutter(
    image: NDArray[np.float32],
    velocity: NDArray[np.float32],
    *,
    exposure_secs: float,
    readout_secs: float,
) -> NDArray[np.float32]:
    """Integrates ``image`` over the exposure along ``velocity``, row-shifted by the readout.

    With both times 0 the image is returned unchanged.
    """
    if image.shape != velocity.shape[:2]:
        raise ValueError(f"velocity {velocity.shape} does not match the image {image.shape}")
    if exposure_secs <= 0 and readout_secs <= 0:
        return image
    h, w = image.shape
    speed = float(np.sqrt((velocity.astype(np.float64) ** 2).sum(axis=2)).max())
    samples = (
        1
        if exposure_secs <= 0
        else min(MAX_BLUR_SAMPLES, max(1, math.ceil(speed * exposure_secs / _STEP_PX)))
    )
    row_time = ((np.arange(h, dtype=np.float32) - (h - 1) / 2) / h * readout_secs)[:, None]
    grid_x, grid_y = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    acc = np.zeros_like(image, dtype=np.float32)
    for k in range(samples):
        tau = row_time + np.float32(((k + 0.5) / samples - 0.5) * exposure_secs)
        map_x = grid_x - tau * velocity[..., 0]
        map_y = grid_y - tau * velocity[..., 1]
        acc += cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return acc / np.float32(samples)
