"""Smooth 6-DoF camera paths through the free region of a scene.

Positions and angles are sums of sinusoids of time, so poses are smooth (C∞) and can be
evaluated at any instant (motion blur integrates over sub-frame times). Orientation is built from
yaw, pitch and roll in the world (z up); the camera frame is x right, y down, z forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from srvo.data.scene import SceneSpec

__all__ = ["CameraPath", "PanPath", "path_for_scene", "world_from_camera_from_angles"]

_UP = np.array([0.0, 0.0, 1.0])


def world_from_camera_from_angles(
    position: NDArray[np.float64], yaw_rad: float, pitch_rad: float, roll_rad: float
) -> NDArray[np.float64]:
    """The 4×4 camera-to-world pose looking along (yaw, pitch), rolled about the view axis."""
    forward = np.array(
        [
            math.cos(pitch_rad) * math.cos(yaw_rad),
            math.cos(pitch_rad) * math.sin(yaw_rad),
            math.sin(pitch_rad),
        ]
    )
    right = np.cross(forward, _UP)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    right, down = c * right + s * down, -s * right + c * down
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, down, forward, position
    return pose


@dataclass(frozen=True)
class CameraPath:
    """A smooth path: a loop (or a straight run) with sinusoidal sway in position and angles.

    Attributes:
        centre: Loop centre (or start of the run), metres.
        radii: Loop semi-axes along x and y, metres (``radii[1] == 0`` for a straight run).
        speed_mps: Mean speed along the path.
        look_offset_rad: Yaw of the view relative to the direction of motion.
        sway: Amplitudes ``(lateral m, vertical m, yaw rad, pitch rad, roll rad)``.
        phases: Phases of the sway terms.
    """

    centre: tuple[float, float, float]
    radii: tuple[float, float]
    speed_mps: float
    look_offset_rad: float
    sway: tuple[float, float, float, float, float]
    phases: tuple[float, float, float, float, float]

    def world_from_camera(self, t_secs: float) -> NDArray[np.float64]:
        """The 4×4 camera-to-world pose at time ``t_secs``."""
        cx, cy, cz = self.centre
        lat, vert, yaw_a, pitch_a, roll_a = self.sway
        p = self.phases
        if self.radii[1] == 0.0:  # straight run along +x
            x = cx + self.speed_mps * t_secs
            y = cy + lat * math.sin(0.7 * t_secs + p[0])
            heading = math.atan2(lat * 0.7 * math.cos(0.7 * t_secs + p[0]), self.speed_mps)
        else:
            a, b = self.radii
            omega = self.speed_mps / (0.5 * (a + b))
            theta = omega * t_secs
            r_scale = 1.0 + (lat / max(a, b)) * math.sin(1.3 * theta + p[0])
            x = cx + a * r_scale * math.cos(theta)
            y = cy + b * r_scale * math.sin(theta)
            heading = math.atan2(b * math.cos(theta), -a * math.sin(theta))
        z = cz + vert * math.sin(0.9 * t_secs + p[1])
        yaw = heading + self.look_offset_rad + yaw_a * math.sin(0.5 * t_secs + p[2])
        pitch = pitch_a * math.sin(0.6 * t_secs + p[3])
        roll = roll_a * math.sin(0.8 * t_secs + p[4])
        return world_from_camera_from_angles(np.array([x, y, z]), yaw, pitch, roll)

    def poses(self, times_secs: NDArray[np.float64]) -> NDArray[np.float64]:
        """Poses at many instants, ``(n, 4, 4)``."""
        return np.stack([self.world_from_camera(float(t)) for t in times_secs])


@dataclass(frozen=True)
class PanPath:
    """A base path whose view pans about the world's vertical axis (z), as a hand-held turn.

    After ``start_secs`` of the base path alone (time for a monocular start-up), the yaw
    offset is ``ψ(t) = (ω_max / ω)(1 − cos ω(t − start))`` with ``ω = 2π / period_secs``:
    the camera turns out and back once per period, at a rate ``ω_max sin ω(t − start)``
    that peaks at ``peak_rate_rad_per_s``.

    Attributes:
        base: The path the camera moves along.
        peak_rate_rad_per_s: Largest turn rate (6° per frame at 30 fps is π rad/s).
        period_secs: Period of the out-and-back turn.
        start_secs: Time before the pan starts.
    """

    base: CameraPath
    peak_rate_rad_per_s: float
    period_secs: float = 4.0
    start_secs: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.peak_rate_rad_per_s) and self.peak_rate_rad_per_s >= 0):
            raise ValueError(f"peak_rate_rad_per_s must be >= 0, got {self.peak_rate_rad_per_s}")
        if not (math.isfinite(self.period_secs) and self.period_secs > 0):
            raise ValueError(f"period_secs must be positive, got {self.period_secs}")
        if not (math.isfinite(self.start_secs) and self.start_secs >= 0):
            raise ValueError(f"start_secs must be >= 0, got {self.start_secs}")

    def pan_rad(self, t_secs: float) -> float:
        """The yaw offset ``ψ(t)``, radians."""
        tau = max(0.0, t_secs - self.start_secs)
        omega = 2 * math.pi / self.period_secs
        return self.peak_rate_rad_per_s / omega * (1.0 - math.cos(omega * tau))

    def world_from_camera(self, t_secs: float) -> NDArray[np.float64]:
        """The 4×4 camera-to-world pose at time ``t_secs``."""
        pose = self.base.world_from_camera(t_secs)
        c, s = math.cos(self.pan_rad(t_secs)), math.sin(self.pan_rad(t_secs))
        turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pose[:3, :3] = turn @ pose[:3, :3]
        return pose

    def poses(self, times_secs: NDArray[np.float64]) -> NDArray[np.float64]:
        """Poses at many instants, ``(n, 4, 4)``."""
        return np.stack([self.world_from_camera(float(t)) for t in times_secs])


def path_for_scene(
    scene: SceneSpec, seed: int, *, speed_mps: float | None = None, rotation_scale: float = 1.0
) -> CameraPath:
    """A seeded path that stays in ``scene``'s free region.

    ``rotation_scale`` multiplies the yaw, pitch and roll sway (harder sequences rotate more).
    """
    k = rotation_scale
    rng = np.random.default_rng([seed, 7])
    p = [float(v) for v in rng.uniform(0, 2 * math.pi, size=5)]
    phases = (p[0], p[1], p[2], p[3], p[4])
    r = scene.path_radius
    if scene.name == "corridor":
        start = (-scene.length / 2 + 1.5, 0.0, scene.path_centre[2])
        return CameraPath(
            start, (0.0, 0.0), speed_mps or 0.8, 0.0, (r, 0.1, 0.35 * k, 0.08 * k, 0.05 * k), phases
        )
    # Loops look outwards-forward: sideways motion gives the parallax monocular start-up needs.
    speed = speed_mps or (0.5 if scene.name == "room" else 1.2)
    radii = (r * float(rng.uniform(0.9, 1.1)), r * float(rng.uniform(0.7, 0.9)))
    look = -math.radians(float(rng.uniform(50, 70)))
    return CameraPath(
        scene.path_centre, radii, speed, look, (0.15 * r, 0.1, 0.2 * k, 0.08 * k, 0.05 * k), phases
    )
