"""Synthetic scene layouts: a furnished room, a corridor and an open courtyard.

A scene is a list of oriented boxes (z up, metres): one enclosing box seen from inside (the
room, the corridor, the sky box with its ground) and boxes seen from outside (furniture,
cabinets, buildings). Layouts are drawn from a seeded generator and leave the camera's path
free (see :mod:`srvo.data.camera_path`). The compiled renderer takes them as
:class:`srvo._srvo.Scene`; this module only describes them.

Row layout of the renderer's ``boxes`` array (46 float64 columns): the 3×4 ``world_from_box``
(row-major), half extents (3), inside flag (1), then for faces ``+x −x +y −y +z −z`` five values
each: texture index, texels per metre, texture offset u, v, albedo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from srvo._srvo import Scene
from srvo.data.textures import make_textures

__all__ = ["SCENES", "BoxSpec", "SceneSpec", "build_scene"]

SCENES = ("room", "corridor", "open")
"""Names of the built-in layouts."""

_FACES = 6


@dataclass(frozen=True)
class BoxSpec:
    """One box: centre, yaw about z, half extents, inside flag, and per-face textures.

    Attributes:
        centre: Box centre in the world, metres.
        yaw_rad: Rotation about the world z axis.
        half_extents: Half sizes along the box axes, metres.
        inside: Seen from inside (an enclosure) rather than outside.
        textures: Texture index per face (``+x −x +y −y +z −z``).
        texels_per_metre: Texture scale per face.
        albedo: Albedo per face.
    """

    centre: tuple[float, float, float]
    yaw_rad: float
    half_extents: tuple[float, float, float]
    inside: bool
    textures: tuple[int, ...]
    texels_per_metre: tuple[float, ...]
    albedo: tuple[float, ...]
    offsets: tuple[tuple[float, float], ...] = field(default=((0.0, 0.0),) * _FACES)

    def row(self) -> NDArray[np.float64]:
        """The renderer's 46-value row for this box."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        pose = [
            c,
            -s,
            0.0,
            self.centre[0],
            s,
            c,
            0.0,
            self.centre[1],
            0.0,
            0.0,
            1.0,
            self.centre[2],
        ]
        values = [*pose, *self.half_extents, 1.0 if self.inside else 0.0]
        for f in range(_FACES):
            values += [
                float(self.textures[f]),
                self.texels_per_metre[f],
                self.offsets[f][0],
                self.offsets[f][1],
                self.albedo[f],
            ]
        return np.asarray(values, dtype=np.float64)


@dataclass(frozen=True)
class SceneSpec:
    """A layout: its boxes, textures, light, and the region the camera path may use.

    Attributes:
        name: Layout name.
        boxes: The boxes.
        textures: Grey float32 textures the boxes index.
        light_towards: Direction towards the light (world).
        ambient: Ambient share of the shading.
        path_centre: Centre of the camera's free region, metres.
        path_radius: Radius (or half-width) of the camera's free region, metres.
        length: Extent along x of a corridor, metres (0 for other layouts).
    """

    name: str
    boxes: list[BoxSpec]
    textures: list[NDArray[np.float32]]
    light_towards: tuple[float, float, float]
    ambient: float
    path_centre: tuple[float, float, float]
    path_radius: float
    length: float = 0.0

    def compile(self) -> Scene:
        """The renderer's :class:`~srvo._srvo.Scene`."""
        rows = np.stack([b.row() for b in self.boxes])
        return Scene(self.textures, rows, light_towards=self.light_towards, ambient=self.ambient)


def _faces(rng: np.random.Generator, n_textures: int, tpm: tuple[float, float]) -> dict[str, Any]:
    return {
        "textures": tuple(int(rng.integers(n_textures)) for _ in range(_FACES)),
        "texels_per_metre": tuple(float(rng.uniform(*tpm)) for _ in range(_FACES)),
        "albedo": tuple(float(rng.uniform(0.75, 1.0)) for _ in range(_FACES)),
        "offsets": tuple(
            (float(rng.uniform(0, 512)), float(rng.uniform(0, 512))) for _ in range(_FACES)
        ),
    }


def _room(rng: np.random.Generator) -> SceneSpec:
    textures = make_textures(rng, 12)
    hx, hy, hz = 3.0, 2.5, 1.4
    boxes = [
        BoxSpec((0.0, 0.0, hz), 0.0, (hx, hy, hz), True, **_faces(rng, len(textures), (150, 220)))
    ]
    # Furniture along the walls: cabinets, shelves, tables; the middle stays free for the camera.
    for k in range(10):
        side = k % 4
        bx, by, bz = rng.uniform(0.25, 0.6), rng.uniform(0.2, 0.45), rng.uniform(0.3, 0.9)
        along = rng.uniform(-0.75, 0.75)
        if side in (0, 1):
            x = (hx - by - 0.05) * (1 if side == 0 else -1)
            centre, yaw = (x, along * (hy - bx), bz), math.pi / 2
        else:
            y = (hy - by - 0.05) * (1 if side == 2 else -1)
            centre, yaw = (along * (hx - bx), y, bz), 0.0
        yaw += rng.uniform(-0.25, 0.25)
        boxes.append(
            BoxSpec(centre, yaw, (bx, by, bz), False, **_faces(rng, len(textures), (180, 300)))
        )
    return SceneSpec("room", boxes, textures, (0.3, 0.2, 1.0), 0.45, (0.0, 0.0, 1.3), 0.9)


def _corridor(rng: np.random.Generator, length: float) -> SceneSpec:
    textures = make_textures(rng, 12)
    hx, hy, hz = length / 2, 1.1, 1.5
    boxes = [
        BoxSpec((0.0, 0.0, hz), 0.0, (hx, hy, hz), True, **_faces(rng, len(textures), (120, 200)))
    ]
    x = -hx + 1.0
    while x < hx - 1.0:
        side = 1 if rng.random() < 0.5 else -1
        bx, by, bz = rng.uniform(0.3, 0.8), rng.uniform(0.08, 0.25), rng.uniform(0.4, 1.2)
        boxes.append(
            BoxSpec(
                (x + bx, side * (hy - by), bz),
                0.0,
                (bx, by, bz),
                False,
                **_faces(rng, len(textures), (180, 300)),
            )
        )
        x += 2 * bx + rng.uniform(0.4, 1.5)
    return SceneSpec(
        "corridor", boxes, textures, (0.2, -0.3, 1.0), 0.5, (0.0, 0.0, 1.4), 0.25, length
    )


def _open(rng: np.random.Generator) -> SceneSpec:
    textures = make_textures(rng, 12)
    # Sky box: its floor is the ground, its walls and top a distant backdrop.
    sky = _faces(rng, len(textures), (20, 40))
    boxes = [BoxSpec((0.0, 0.0, 30.0), 0.0, (60.0, 60.0, 30.0), True, **sky)]
    for _ in range(22):
        r, a = rng.uniform(9.0, 28.0), rng.uniform(0, 2 * math.pi)
        half = (rng.uniform(1.0, 4.0), rng.uniform(1.0, 4.0), rng.uniform(1.5, 6.0))
        centre = (r * math.cos(a), r * math.sin(a), half[2])
        boxes.append(
            BoxSpec(
                centre, rng.uniform(0, math.pi), half, False, **_faces(rng, len(textures), (40, 90))
            )
        )
    for _ in range(10):  # benches and crates near the path give close-range parallax
        r, a = rng.uniform(5.5, 8.0), rng.uniform(0, 2 * math.pi)
        half = (rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.9), rng.uniform(0.2, 0.8))
        centre = (r * math.cos(a), r * math.sin(a), half[2])
        boxes.append(
            BoxSpec(
                centre,
                rng.uniform(0, math.pi),
                half,
                False,
                **_faces(rng, len(textures), (120, 220)),
            )
        )
    return SceneSpec("open", boxes, textures, (0.4, 0.3, 1.0), 0.4, (0.0, 0.0, 1.6), 3.5)


def build_scene(name: str, seed: int, *, corridor_length: float = 30.0) -> SceneSpec:
    """The layout ``name`` (one of :data:`SCENES`) drawn with ``seed``.

    Raises:
        ValueError: Unknown name.
    """
    rng = np.random.default_rng([seed, SCENES.index(name) if name in SCENES else 0])
    if name == "room":
        return _room(rng)
    if name == "corridor":
        return _corridor(rng, corridor_length)
    if name == "open":
        return _open(rng)
    raise ValueError(f"unknown scene {name!r}: expected one of {', '.join(SCENES)}")
