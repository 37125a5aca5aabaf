"""Training-time degradations drawn per patch from a seeded generator (numpy + OpenCV, no torch).

Real low-cost cameras differ from the paper's degradation (antialiased bicubic + exactly 0/255
impulses) in their reduction kernel, blur, noise, compression and response. A
:class:`Degradation` is one draw of all of them; :func:`draw_degradation` makes it from an
:class:`AugmentConfig` and a ``numpy.random.Generator``, and :func:`degrade_patch` applies it to
an HR patch. The same generator state gives the same bytes (the tests assert it).

Order, as a camera: orientation (flip / 90° rotation) and photometric change (exposure gain,
gamma) of the *scene*, applied to the target too; optical blur (Gaussian of random width or a
defocus disk) in HR pixels; the reduction to the LR grid by one of :data:`KERNELS`; sensor
noise (signal-dependent Gaussian: shot + read); 8-bit rounding; JPEG at a random quality;
salt-and-pepper at a random density in ``[0, impulse_max]`` (after JPEG, as
:mod:`srvo.data.camera_model`).

Kernels:

- ``"bicubic_aa"``: the data layer's antialiased bicubic (MATLAB/PIL, a = −0.5), the training
  kernel of the shipped models;
- ``"area"``: pixel-area integration (OpenCV ``INTER_AREA``), what a low-resolution sensor does;
- ``"decimate"``: plain cubic interpolation at the LR pixel centres, no prefilter (aliased).

Content: :func:`package_photos` loads the grey photographs that ship inside the installed
packages (scikit-image's ``skimage.data`` and matplotlib's sample data, no download), minus
:data:`HELD_OUT_PHOTOS`, which are kept for testing, and :data:`UNTRAINED_PHOTOS`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from srvo.data.camera_model.sensor import jpeg_round_trip, salt_and_pepper
from srvo.data.resize import bicubic_resize

__all__ = [
    "HELD_OUT_PHOTOS",
    "KERNELS",
    "PHOTOS",
    "UNTRAINED_PHOTOS",
    "AugmentConfig",
    "Degradation",
    "degrade_patch",
    "draw_degradation",
    "orient",
    "package_photos",
    "reduce",
]

logger = logging.getLogger(__name__)

KERNELS: tuple[str, ...] = ("bicubic_aa", "area", "decimate")
"""Reduction kernels (see the module docstring)."""
PHOTOS: tuple[str, ...] = (
    "astronaut",
    "brick",
    "camera",
    "cat",
    "coffee",
    "coins",
    "grass",
    "gravel",
    "hubble_deep_field",
    "immunohistochemistry",
    "moon",
    "page",
    "retina",
    "rocket",
    "text",
    "motorcycle_left",
    "motorcycle_right",
    "grace_hopper",
)
"""Photographs that ship inside the installed packages (no download needed): ``skimage.data``'s,
the two views of its ``stereo_motorcycle`` pair, and matplotlib's ``grace_hopper.jpg``."""
HELD_OUT_PHOTOS: tuple[str, ...] = ("grace_hopper", "motorcycle_left")
"""Photographs never used for training: the held-out real-photo test set.

Neither is among the renderer's textures (:data:`srvo.data.textures.PHOTOS`): a photo that
textures the training renders has been trained on, even if it is not a training photo itself.
Until 2026-12-25 this set was camera, coffee and gravel, which texture every rendered scene."""
UNTRAINED_PHOTOS: tuple[str, ...] = ("motorcycle_right",)
"""Photographs kept out of training without being test photos: the other view of a held-out
stereo pair shows the same scene."""


@dataclass(frozen=True)
class AugmentConfig:
    """The ranges :func:`draw_degradation` samples from.

    Attributes:
        kernels: Reduction kernels, drawn uniformly.
        blur_prob: Probability of a blur before the reduction.
        defocus_share: Share of the blurs that are a defocus disk instead of a Gaussian.
        blur_sigma: Gaussian σ range in HR pixels.
        defocus_radius: Disk radius range in HR pixels.
        noise_prob: Probability of sensor noise.
        shot: Range of the shot-noise coefficient ``a`` (variance ``a·x`` on the ``[0, 1]`` scale).
        read_sigma: Range of the read-noise σ on the ``[0, 1]`` scale.
        jpeg_prob: Probability of a JPEG round trip.
        jpeg_quality: Quality range (inclusive).
        photometric_prob: Probability of an exposure/gamma change.
        gain: Exposure gain range.
        gamma: Gamma range (applied as ``x ** gamma``).
        impulse_max: Salt-and-pepper density is uniform on ``[0, impulse_max]``.
        orient: Random flips and 90° rotations.
    """

    kernels: tuple[str, ...] = KERNELS
    blur_prob: float = 0.5
    defocus_share: float = 0.3
    blur_sigma: tuple[float, float] = (0.3, 1.6)
    defocus_radius: tuple[float, float] = (0.7, 2.2)
    noise_prob: float = 0.5
    shot: tuple[float, float] = (0.0, 0.002)
    read_sigma: tuple[float, float] = (0.0, 0.01)
    jpeg_prob: float = 0.3
    jpeg_quality: tuple[int, int] = (50, 95)
    photometric_prob: float = 0.5
    gain: tuple[float, float] = (0.7, 1.3)
    gamma: tuple[float, float] = (0.8, 1.25)
    impulse_max: float = 0.01
    orient: bool = True

    def validate(self) -> None:
        """Raises ``ValueError`` on an unknown kernel or a probability/range out of bounds."""
        unknown = set(self.kernels) - set(KERNELS)
        if not self.kernels or unknown:
            raise ValueError(f"kernels must be a non-empty subset of {KERNELS}, got {self.kernels}")
        for name in ("blur_prob", "defocus_share", "noise_prob", "jpeg_prob", "photometric_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 <= self.impulse_max <= 1.0:
            raise ValueError(f"impulse_max must be in [0, 1], got {self.impulse_max}")
        for name in ("blur_sigma", "defocus_radius", "shot", "read_sigma", "gain", "gamma"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"{name} must satisfy 0 <= low <= high, got {(lo, hi)}")
        q_lo, q_hi = self.jpeg_quality
        if not 1 <= q_lo <= q_hi <= 100:
            raise ValueError(
                f"jpeg_quality must satisfy 1 <= low <= high <= 100, got {(q_lo, q_hi)}"
            )


@dataclass(frozen=True)
class Degradation:
    """One draw of every degradation parameter (``0``/``None`` = stage off).

    Attributes:
        orientation: 0–7: bit 0 flips left-right, bit 1 up-down, bit 2 transposes.
        gain: Exposure gain.
        gamma: Response exponent.
        blur: ``"none"``, ``"gaussian"`` or ``"defocus"``.
        blur_width: σ or disk radius in HR pixels.
        kernel: Reduction kernel.
        shot: Shot-noise coefficient.
        read_sigma: Read-noise σ.
        jpeg_quality: ``None`` for no JPEG.
        impulses: Salt-and-pepper fraction.
    """

    orientation: int = 0
    gain: float = 1.0
    gamma: float = 1.0
    blur: str = "none"
    blur_width: float = 0.0
    kernel: str = "bicubic_aa"
    shot: float = 0.0
    read_sigma: float = 0.0
    jpeg_quality: int | None = None
    impulses: float = 0.004


def draw_degradation(config: AugmentConfig, rng: np.random.Generator) -> Degradation:
    """Draws one :class:`Degradation` (the same number of draws whatever is switched on)."""
    u = rng.random(8)
    orientation = int(rng.integers(8)) if config.orient else 0
    photometric = u[0] < config.photometric_prob
    gain = float(rng.uniform(*config.gain))
    gamma = float(math.exp(rng.uniform(math.log(config.gamma[0]), math.log(config.gamma[1]))))
    blur = "none"
    if u[1] < config.blur_prob:
        blur = "defocus" if u[2] < config.defocus_share else "gaussian"
    width_range = config.defocus_radius if blur == "defocus" else config.blur_sigma
    blur_width = float(rng.uniform(*width_range))
    kernel = config.kernels[int(rng.integers(len(config.kernels)))]
    noisy = u[3] < config.noise_prob
    shot, read = float(rng.uniform(*config.shot)), float(rng.uniform(*config.read_sigma))
    quality = int(rng.integers(config.jpeg_quality[0], config.jpeg_quality[1] + 1))
    impulses = float(rng.uniform(0.0, config.impulse_max))
    return Degradation(
        orientation=orientation,
        gain=gain if photometric else 1.0,
        gamma=gamma if photometric else 1.0,
        blur=blur,
        blur_width=blur_width if blur != "none" else 0.0,
        kernel=kernel,
        shot=shot if noisy else 0.0,
        read_sigma=read if noisy else 0.0,
        jpeg_quality=quality if u[4] < config.jpeg_prob else None,
        impulses=impulses,
    )


def orient(image: NDArray[np.float32], code: int) -> NDArray[np.float32]:
    """Applies orientation ``code`` (see :class:`Degradation`); square patches keep their shape."""
    out = image
    if code & 1:
        out = out[:, ::-1]
    if code & 2:
        out = out[::-1, :]
    if code & 4:
        out = out.T
    return np.ascontiguousarray(out)


def _disk(radius: float) -> NDArray[np.float32]:
    r = math.ceil(radius)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1].astype(np.float64)
    # anti-aliased disk: coverage of each pixel by the circle, 4×4 supersampled
    sub = (np.arange(4) + 0.5) / 4 - 0.5
    cover = np.zeros_like(yy)
    for dy in sub:
        for dx in sub:
            cover += ((yy + dy) ** 2 + (xx + dx) ** 2 <= radius * radius).astype(np.float64)
    kernel: NDArray[np.float32] = (cover / cover.sum()).astype(np.float32)
    return kernel


def reduce(image: NDArray[np.float32], width: int, height: int, kernel: str) -> NDArray[np.float32]:
    """Resamples a float image to ``width × height`` with a :data:`KERNELS` kernel.

    Raises:
        ValueError: Unknown kernel.
    """
    if kernel == "bicubic_aa":
        return bicubic_resize(image, width, height)
    if kernel == "area":
        return np.asarray(
            cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA), np.float32
        )
    if kernel == "decimate":
        return np.asarray(
            cv2.resize(image, (width, height), interpolation=cv2.INTER_CUBIC), np.float32
        )
    raise ValueError(f"unknown kernel {kernel!r}; expected one of {KERNELS}")


def degrade_patch(
    hr: NDArray[np.float32],
    lr_size: tuple[int, int],
    d: Degradation,
    rng: np.random.Generator,
) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Applies ``d`` to an HR patch (float ``[0, 1]``); returns the LR input and the new target.

    Args:
        hr: HR patch, float32 on ``[0, 1]``.
        lr_size: LR ``(width, height)`` (of the *oriented* patch; use square patches).
        d: The degradation.
        rng: Draws the noise and impulse positions.

    Returns:
        ``(lr, target)``: the uint8 LR frame and the oriented, photometrically changed HR patch
        (float32 on ``[0, 1]``), which is what the network must reproduce.
    """
    target = orient(hr, d.orientation)
    if d.gain != 1.0 or d.gamma != 1.0:
        changed = np.clip(target * np.float32(d.gain), 0.0, 1.0) ** np.float32(d.gamma)
        target = np.asarray(changed, np.float32)
    scene: NDArray[np.float32] = target
    if d.blur == "gaussian":
        scene = np.asarray(
            cv2.GaussianBlur(scene, (0, 0), d.blur_width, borderType=cv2.BORDER_REFLECT),
            np.float32,
        )
    elif d.blur == "defocus":
        kernel = _disk(d.blur_width)
        scene = np.asarray(
            cv2.filter2D(scene, -1, kernel, borderType=cv2.BORDER_REFLECT), np.float32
        )
    lr = reduce(np.asarray(scene, np.float32), lr_size[0], lr_size[1], d.kernel)
    if d.shot > 0 or d.read_sigma > 0:
        sigma = np.sqrt(d.shot * np.clip(lr, 0.0, 1.0) + d.read_sigma**2)
        lr = lr + sigma * rng.standard_normal(lr.shape).astype(np.float32)
    lr8 = np.clip(np.rint(lr * 255.0), 0, 255).astype(np.uint8)
    if d.jpeg_quality is not None:
        lr8 = jpeg_round_trip(lr8, d.jpeg_quality)
    if d.impulses > 0:
        lr8, _ = salt_and_pepper(lr8, d.impulses, rng)
    return lr8, target


def package_photos(
    names: tuple[str, ...] | None = None, *, held_out: bool = False
) -> dict[str, NDArray[np.uint8]]:
    """Grey uint8 photographs from the installed packages (:data:`PHOTOS`).

    Args:
        names: Which (default: the training photos, :data:`PHOTOS` minus
            :data:`HELD_OUT_PHOTOS` and :data:`UNTRAINED_PHOTOS`).
        held_out: Return :data:`HELD_OUT_PHOTOS` instead.

    Photos that fail to load (an older package without one of them) are skipped with a log
    line.
    """
    if names is None:
        kept_out = set(HELD_OUT_PHOTOS) | set(UNTRAINED_PHOTOS)
        names = HELD_OUT_PHOTOS if held_out else tuple(p for p in PHOTOS if p not in kept_out)
    out: dict[str, NDArray[np.uint8]] = {}
    for name in names:
        try:
            image = _load_photo(name)
        except Exception as error:  # missing function or a file that needs a download
            logger.info("skipping photo %s: %s", name, error)
            continue
        if image.ndim == 3:
            rgb = image[..., :3].astype(np.float64)
            image = rgb @ np.array([0.299, 0.587, 0.114])
        if image.dtype != np.uint8:
            lo, hi = float(image.min()), float(image.max())
            image = (image - lo) / max(hi - lo, 1e-12) * 255.0
        out[name] = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return out


def _load_photo(name: str) -> NDArray[Any]:
    """One of :data:`PHOTOS` as its package stores it (grey or RGB)."""
    from skimage import data as skdata

    if name in ("motorcycle_left", "motorcycle_right"):
        left, right, _ = getattr(skdata, "stereo_motorcycle")()  # noqa: B009 (untyped in stubs)
        return np.asarray(left if name == "motorcycle_left" else right)
    if name == "grace_hopper":
        from matplotlib import cbook
        from PIL import Image

        with Image.open(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)) as image:
            return np.asarray(image)
    return np.asarray(getattr(skdata, name)())
