"""Surface textures for synthetic scenes: real photographs shipped inside scikit-image's wheel,
modulated by seeded procedural noise so that no two faces repeat exactly.

The photographs are loaded once per process (no download: only images inside the wheel are
used) and reduced to at most 512 texels a side.
"""

from __future__ import annotations

from functools import cache

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["PHOTOS", "make_textures", "photo"]

PHOTOS = (
    "brick",
    "camera",
    "grass",
    "gravel",
    "moon",
    "coins",
    "astronaut",
    "coffee",
    "chelsea",
    "rocket",
    "hubble_deep_field",
    "page",
)
"""scikit-image sample images used as textures (all bundled in its wheel)."""

_MAX_SIDE = 512


@cache
def photo(name: str) -> NDArray[np.float32]:
    """A bundled scikit-image photograph: grey float32 in ``[0, 1]``, at most 512 texels a side."""
    from skimage import data  # imported lazily: it is slow and only needed here

    image = np.asarray(getattr(data, name)())
    if image.ndim == 3:
        image = cv2.cvtColor(image[..., :3].astype(np.uint8), cv2.COLOR_RGB2GRAY)
    gray = image.astype(np.float32)
    gray /= 255.0 if gray.max() > 1.0 else 1.0
    scale = _MAX_SIDE / max(gray.shape)
    if scale < 1.0:
        size = (round(gray.shape[1] * scale), round(gray.shape[0] * scale))
        gray = np.asarray(cv2.resize(gray, size, interpolation=cv2.INTER_AREA), dtype=np.float32)
    out = np.ascontiguousarray(gray)
    out.setflags(write=False)
    return out


def _fractal_noise(
    rng: np.random.Generator, height: int, width: int, octaves: int = 4
) -> NDArray[np.float32]:
    """Tileable multi-octave value noise in roughly ``[-1, 1]``."""
    total = np.zeros((height, width), dtype=np.float32)
    amplitude, weight = 1.0, 0.0
    for octave in range(octaves):
        cells = 2 ** (octave + 2)
        coarse = rng.uniform(-1.0, 1.0, size=(cells, cells)).astype(np.float32)
        # Wrap-around cubic upsampling keeps the noise tileable like the texture addressing.
        tiled = np.tile(coarse, (3, 3))
        up = cv2.resize(tiled, (3 * width, 3 * height), interpolation=cv2.INTER_CUBIC)
        total += amplitude * up[height : 2 * height, width : 2 * width]
        weight += amplitude
        amplitude *= 0.55
    return total / weight


def make_textures(rng: np.random.Generator, count: int) -> list[NDArray[np.float32]]:
    """``count`` distinct textures: photographs (cycled) times ``1 + 0.35·noise``, in [0.02, 1]."""
    textures = []
    for i in range(count):
        base = photo(PHOTOS[i % len(PHOTOS)])
        if rng.random() < 0.5:
            base = base[:, ::-1]
        noise = _fractal_noise(rng, *base.shape)
        # Stretch contrast to a common range so every surface carries gradients.
        lo, hi = np.percentile(base, [2, 98])
        stretched = (base - lo) / max(hi - lo, 1e-3) * 0.7 + 0.15
        tex = np.clip(stretched * (1.0 + 0.35 * noise), 0.02, 1.0).astype(np.float32)
        textures.append(np.ascontiguousarray(tex))
    return textures
