"""Online vignetting estimate from the odometry's own map, for cameras without ``vignette.png``.

The idea is that of Bergmann, Wang and Cremers, "Online Photometric Calibration of Auto
Exposure Video for Realtime Visual Odometry and SLAM" (2018): a scene point seen at several
image radii has one radiance ``L_j``, so the ratios of its observed intensities are the ratios
of the vignetting (and of the frames' exposures). Model, per observation of point ``j`` in
frame ``i`` at squared radius ``r²`` (over the half-diagonal, from the image centre)::

    log I_ij = log e_i + log L_j + a1 r² + a2 r⁴ + a3 r⁶        V(r) = exp(a1 r² + a2 r⁴ + a3 r⁶)

This is Bergmann's radial polynomial moved into the log domain (``V(0) = 1``; ``1 − 0.3 r²``
is matched to 6e-5 on ``r ≤ 1``). The difference from the paper is that the response is not
fitted jointly: the fit takes the frames as they come (linear, or linearised by ``pcalib.txt``),
and without ``pcalib.txt`` its exposures ``e_i`` give a gamma response afterwards, against the
exposures of ``times.txt`` (:mod:`srvo.response`; on a gamma camera the fit finds
``V^(1/γ)``, see :meth:`VignetteEstimate.raised`). Written like this, the fit is linear:
the point radiances are eliminated by centring every point's observations on their mean, the
coefficients ``a`` come from a 3-column least-squares problem, and the exposures ``e_i`` from
means over frames, alternated a few times inside an iteratively reweighted (Huber) loop that
scales its threshold by the median absolute residual, so occlusions and points with a wrong
depth are down-weighted.

Observations come from the map's points (:meth:`srvo._srvo.Odometry.points`) projected into
the frames with the tracked poses. The points are where the image gradient is high, where a
sub-pixel pose or depth error changes the sampled intensity most, so the frames are blurred
(``blur_sigma``) and only samples whose blurred gradient is small relative to the intensity
(``max_relative_gradient``) are kept. On a 320×240 room rendered with a ``1 − 0.3 r²``
fall-off (80 frames, odometry run on the uncorrected frames), that choice took the largest
error of the estimate from 0.031 (no gradient test, σ = 1) to 0.005.

:class:`OnlineVignette` keeps the last frames of the current segment, refits every few frames
and declares convergence when two fits in a row agree everywhere on ``0 ≤ r ≤ 1``; from then on
:meth:`OnlineVignette.correct` divides incoming frames by the estimate (the estimate is frozen:
the frames it was fitted on were uncorrected). ``run_odometry(online_vignette=True)`` and
``srvo vo --online-vignette [--vignette-out V.png]`` use it, and when it converges early (by
default within 300 frames) they start the odometry again from the first frame with every frame
corrected: the keyframes made before convergence keep their uncorrected intensities, and a
window that mixes them with corrected frames is what kept the mid-run switch from helping
(:data:`srvo.vo.DEFAULT_VIGNETTE_REPLAY_FRAMES`). At convergence it also fits the response
(:attr:`OnlineVignette.response`); the replay then linearises the frames with it
(:meth:`OnlineVignette.linearize`) and divides them by the vignette raised to ``γ̂``. On that
replay it fits again, on the linearised frames, to refine ``γ̂`` (the first is biased low,
see :mod:`srvo.response`), and asks for one more replay, linearised with the refined ``γ̂``,
when it moved by more than :data:`srvo.response.RESTART_TOLERANCE`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from srvo.response import (
    RESTART_TOLERANCE,
    ResponseEstimate,
    fit_gamma_response,
    group_means,
    huber_weights,
)

__all__ = [
    "OnlineVignette",
    "VignetteEstimate",
    "VignetteObservations",
    "fit_vignette",
    "squared_radius",
    "vignette_observations",
    "write_vignette_estimate",
]

DEFAULT_BLUR_SIGMA = 2.0
"""Gaussian blur (pixels) of the frames before sampling."""

DEFAULT_MAX_RELATIVE_GRADIENT = 0.03
"""Samples whose blurred gradient exceeds this fraction of their intensity per pixel are dropped."""

DEFAULT_MIN_VIEWS = 5
"""A point must be sampled in at least this many frames to constrain the ratio."""

_BORDER_PX = 3
_MIN_INTENSITY = 5.0
_MAX_INTENSITY = 250.0
_RADII = np.linspace(0.0, 1.0, 101)


def squared_radius(u: NDArray[np.float64], v: NDArray[np.float64], width: int, height: int) -> Any:
    """``r²`` of pixels ``(u, v)``: distance from the image centre over the half-diagonal."""
    half = 0.5 * math.hypot(width, height)
    return ((u - (width - 1) / 2) ** 2 + (v - (height - 1) / 2) ** 2) / half**2


@dataclass(frozen=True)
class VignetteEstimate:
    """A fitted vignette ``V(r) = exp(a1 r² + a2 r⁴ + a3 r⁶)``.

    Attributes:
        log_coefficients: ``(a1, a2, a3)``.
        observations: Samples used.
        points: Map points sampled.
        frames: Frames sampled.
        residual_scale: Robust standard deviation of the log-intensity residuals.
        exposure_frames: The sampled frames' ids (as in the observations), ascending.
        log_exposures: The fitted ``log e_i`` of those frames (mean 0), the nuisance that
            :mod:`srvo.response` turns into a response estimate.
    """

    log_coefficients: tuple[float, float, float]
    observations: int
    points: int
    frames: int
    residual_scale: float
    exposure_frames: tuple[int, ...] = ()
    log_exposures: tuple[float, ...] = ()

    def factor(self, r2: Any) -> Any:
        """``V`` at squared radii ``r2`` (over the half-diagonal)."""
        a1, a2, a3 = self.log_coefficients
        r2 = np.asarray(r2, dtype=np.float64)
        return np.exp(r2 * (a1 + r2 * (a2 + r2 * a3)))

    def raised(self, power: float) -> VignetteEstimate:
        """``V^power``: the same fall-off seen through a response ``I ∝ E^power``.

        A fit on frames recorded through ``255·(E/255)^(1/γ)`` finds ``V^(1/γ)``; once the
        frames are linearised the vignette they carry is that estimate raised to ``γ``.
        """
        a1, a2, a3 = self.log_coefficients
        return dataclasses.replace(self, log_coefficients=(power * a1, power * a2, power * a3))

    def image(self, width: int, height: int) -> NDArray[np.float32]:
        """The vignette at every pixel of a ``width``×``height`` frame, ``(height, width)``.

        Raises:
            ValueError: A non-positive size.
        """
        if width < 1 or height < 1:
            raise ValueError(f"expected a positive size, got {width}x{height}")
        u = np.arange(width, dtype=np.float64)[None, :]
        v = np.arange(height, dtype=np.float64)[:, None]
        return np.asarray(self.factor(squared_radius(u, v, width, height)), dtype=np.float32)

    def max_difference(self, other: VignetteEstimate) -> float:
        """Largest ``|V − V'|`` over ``0 ≤ r ≤ 1``."""
        r2 = _RADII**2
        return float(np.abs(self.factor(r2) - other.factor(r2)).max())

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready summary (with ``V`` at the corner, ``r = 1``)."""
        return {
            "model": "V(r) = exp(a1 r^2 + a2 r^4 + a3 r^6), r over the half-diagonal",
            "log_coefficients": list(self.log_coefficients),
            "corner_factor": float(self.factor(1.0)),
            "observations": self.observations,
            "points": self.points,
            "frames": self.frames,
            "residual_scale": self.residual_scale,
        }


@dataclass(frozen=True)
class VignetteObservations:
    """Samples for :func:`fit_vignette`: per sample its point, frame, ``r²`` and log intensity."""

    point: NDArray[np.intp]
    frame: NDArray[np.intp]
    r2: NDArray[np.float64]
    log_intensity: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.point)


def _blurred(image: NDArray[np.float32], sigma: float) -> NDArray[np.float32]:
    import cv2

    img = np.ascontiguousarray(image, dtype=np.float32)
    return img if sigma <= 0 else np.asarray(cv2.GaussianBlur(img, (0, 0), sigma))


def _relative_gradient(image: NDArray[np.float32]) -> NDArray[np.float32]:
    import cv2

    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0) / 8.0
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1) / 8.0
    return np.asarray(np.hypot(gx, gy) / np.maximum(image, 1.0), dtype=np.float32)


def vignette_observations(
    frames: list[tuple[NDArray[np.float32], NDArray[np.float64]]],
    points_in_world: NDArray[np.float64],
    k_matrix: NDArray[np.float64],
    *,
    blurred: bool = False,
    blur_sigma: float = DEFAULT_BLUR_SIGMA,
    max_relative_gradient: float = DEFAULT_MAX_RELATIVE_GRADIENT,
    min_views: int = DEFAULT_MIN_VIEWS,
) -> VignetteObservations:
    """Samples of the map's points in the frames.

    Args:
        frames: ``(image (H, W) float32, world_from_camera (4, 4))`` per frame, the images as
            the camera recorded them (no vignette correction), all the same size.
        points_in_world: ``(N, 3)`` map points.
        k_matrix: The pinhole ``K`` of the frames.
        blurred: The images are already blurred by ``blur_sigma`` (skip the blur).
        blur_sigma: Gaussian blur before sampling (0: none).
        max_relative_gradient: Keep samples whose blurred gradient is below this fraction of
            their intensity per pixel.
        min_views: Keep points sampled in at least this many frames.

    Raises:
        ValueError: Frames of different sizes or shapes that are not ``(H, W)``, points not
            ``(N, 3)``, or a ``K`` that is not ``3×3``.
    """
    pts = np.asarray(points_in_world, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"expected (N, 3) points, got {pts.shape}")
    k = np.asarray(k_matrix, dtype=np.float64)
    if k.shape != (3, 3):
        raise ValueError(f"expected a 3x3 K, got {k.shape}")
    import cv2

    shape = None
    columns: list[list[Any]] = [[], [], [], []]
    for fi, (image, world_from_camera) in enumerate(frames):
        img = np.asarray(image)
        if img.ndim != 2 or (shape is not None and img.shape != shape):
            raise ValueError(f"expected (H, W) frames of one size, got {img.shape}")
        shape = img.shape
        height, width = shape
        img = img.astype(np.float32) if blurred else _blurred(img, blur_sigma)
        pose = np.asarray(world_from_camera, dtype=np.float64)
        rotation_cw = pose[:3, :3].T
        in_camera = pts @ rotation_cw.T - rotation_cw @ pose[:3, 3]
        z = in_camera[:, 2]
        front = z > 1e-6
        uv = in_camera[:, :2] / np.where(front, z, 1.0)[:, None]
        u = k[0, 0] * uv[:, 0] + k[0, 2]
        v = k[1, 1] * uv[:, 1] + k[1, 2]
        b = _BORDER_PX
        inside = front & (u > b) & (u < width - 1 - b) & (v > b) & (v < height - 1 - b)
        j = np.flatnonzero(inside)
        if not len(j):
            continue
        mu = u[j].astype(np.float32)[:, None]
        mv = v[j].astype(np.float32)[:, None]
        value = cv2.remap(img, mu, mv, cv2.INTER_LINEAR)[:, 0]
        gradient = cv2.remap(_relative_gradient(img), mu, mv, cv2.INTER_LINEAR)[:, 0]
        good = (
            (value > _MIN_INTENSITY) & (value < _MAX_INTENSITY) & (gradient < max_relative_gradient)
        )
        columns[0].append(j[good])
        columns[1].append(np.full(int(good.sum()), fi, dtype=np.intp))
        columns[2].append(squared_radius(u[j][good], v[j][good], width, height))
        columns[3].append(np.log(value[good].astype(np.float64)))
    if not columns[0]:
        empty = np.zeros(0)
        return VignetteObservations(empty.astype(np.intp), empty.astype(np.intp), empty, empty)
    point, frame, r2, log_i = (np.concatenate(c) for c in columns)
    views = np.zeros(len(pts), dtype=np.int64)
    np.add.at(views, point, 1)  # samples per point (a point is sampled once per frame)
    keep = views[point] >= min_views
    return VignetteObservations(
        point[keep].astype(np.intp), frame[keep].astype(np.intp), r2[keep], log_i[keep]
    )


def fit_vignette(
    observations: VignetteObservations, *, iterations: int = 15, inner: int = 3
) -> VignetteEstimate:
    """Robust fit of ``a`` (and the nuisance exposures and radiances) to ``observations``.

    Raises:
        ValueError: Fewer than 100 observations, or ``iterations`` / ``inner`` below 1.
    """
    if iterations < 1 or inner < 1:
        raise ValueError(f"iterations and inner must be >= 1, got {iterations}, {inner}")
    n = len(observations)
    if n < 100:
        raise ValueError(f"{n} observations; the vignette fit needs at least 100")
    # Compact the ids: only points and frames that were observed.
    _, point = np.unique(observations.point, return_inverse=True)
    frame_ids, frame = np.unique(observations.frame, return_inverse=True)
    n_points, n_frames = int(point.max()) + 1, int(frame.max()) + 1
    r2 = observations.r2
    log_i = observations.log_intensity
    basis = np.stack([r2, r2**2, r2**3], axis=1)
    weights: NDArray[np.float64] = np.ones(n)
    a: NDArray[np.float64] = np.zeros(3)
    log_e: NDArray[np.float64] = np.zeros(n_frames)

    def point_mean(x: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
        return group_means(x, w, point, n_points)[point]

    scale = math.nan
    for _ in range(iterations):
        for _ in range(inner):
            y = log_i - log_e[frame]
            centred_y = y - point_mean(y, weights)
            centred = np.stack(
                [basis[:, c] - point_mean(basis[:, c], weights) for c in range(3)], axis=1
            )
            sw = np.sqrt(weights)
            a = np.asarray(
                np.linalg.lstsq(centred * sw[:, None], centred_y * sw, rcond=None)[0],
                dtype=np.float64,
            )
            z = log_i - basis @ a
            log_l = point_mean(z - log_e[frame], weights)
            log_e = group_means(z - log_l, weights, frame, n_frames)
            log_e -= log_e.mean()
        z = log_i - basis @ a - log_e[frame]
        residual = z - point_mean(z, weights)
        weights, scale = huber_weights(residual, min_threshold=1e-9, min_residual=1e-12)
    return VignetteEstimate(
        (float(a[0]), float(a[1]), float(a[2])),
        observations=n,
        points=n_points,
        frames=n_frames,
        residual_scale=scale,
        exposure_frames=tuple(int(f) for f in frame_ids),
        log_exposures=tuple(float(e) for e in log_e),
    )


class OnlineVignette:
    """Estimates the vignette while the odometry runs, then corrects the frames.

    Call :meth:`add` with every raw frame (before it is tracked) and :meth:`update` after;
    once :attr:`converged`, feed :meth:`correct`'s output to the odometry instead.

    :meth:`update` returns ``True`` when the caller should start the odometry again from the
    first frame (it may, early in a run): at convergence, and on the replay linearised with
    the first ``γ̂`` (:meth:`linearize`) when the refit on those frames moved ``γ̂`` by more
    than ``restart_tolerance``. Either way :meth:`linearize` then gives the frames' inverse
    response. After that second linearisation nothing is refitted.

    Args:
        width, height: Frame size.
        k_matrix: The frames' pinhole ``K``.
        max_frames: Frames kept (the most recent tracked ones of the current segment).
        refit_every: Frames between fits.
        tolerance: Convergence: two fits in a row within this of each other on ``r ≤ 1``.
        min_observations: A fit needs at least this many samples.
        restart_tolerance: Ask for a replay linearised with the refined ``γ̂`` when it differs
            from the one applied by more than this (``math.inf``: never).
    """

    def __init__(
        self,
        width: int,
        height: int,
        k_matrix: NDArray[np.float64],
        *,
        max_frames: int = 40,
        refit_every: int = 10,
        tolerance: float = 0.01,
        min_observations: int = 5000,
        restart_tolerance: float = RESTART_TOLERANCE,
    ) -> None:
        if (
            max_frames < 2
            or refit_every < 1
            or not tolerance > 0
            or min_observations < 100
            or not restart_tolerance >= 0
        ):
            raise ValueError(
                "max_frames >= 2, refit_every >= 1, tolerance > 0, min_observations >= 100 and "
                f"restart_tolerance >= 0 needed, got {max_frames}, {refit_every}, {tolerance}, "
                f"{min_observations}, {restart_tolerance}"
            )
        self.width, self.height = width, height
        self.k_matrix = np.asarray(k_matrix, dtype=np.float64)
        self.max_frames = max_frames
        self.refit_every = refit_every
        self.tolerance = tolerance
        self.min_observations = min_observations
        self.restart_tolerance = restart_tolerance
        self._frames: OrderedDict[int, NDArray[np.float32]] = OrderedDict()
        self._since_fit = 0
        self._correction: NDArray[np.float32] | None = None
        self.estimate: VignetteEstimate | None = None
        """The latest fit on the recorded frames (``None`` before the first)."""
        self._last_fit: VignetteEstimate | None = None  # what convergence compares with
        self.converged_at: int | None = None
        """Frame index at which the estimate converged (then it is frozen)."""
        self.fits = 0
        """How many fits were made."""
        self.response: ResponseEstimate | None = None
        """The best gamma response (:mod:`srvo.response`): fitted at convergence from the fits'
        exposures, then the refined one once the refit converged (``None`` before)."""
        self.first_response: ResponseEstimate | None = None
        """The response fitted at convergence, on the recorded frames."""
        self.applied_response: ResponseEstimate | None = None
        """The estimate of the last :meth:`linearize`: the frames are expected linearised with
        its ``γ̂`` (``None``: as recorded). The refined :attr:`response` differs from it when
        the refit moved ``γ̂`` by no more than ``restart_tolerance`` (no third pass)."""
        self.refit_response: ResponseEstimate | None = None
        """The refit on the linearised frames, once it converged (possibly unobservable: its
        ``reason`` says why, and :attr:`response` then stays the first estimate)."""
        self.refining = False
        """Whether the refit on linearised frames is under way (from the first
        :meth:`linearize` until it converges)."""
        self.refined_at: int | None = None
        """Frame index at which the refit converged."""
        self._exposures_ms: dict[int, float | None] = {}
        # Per fit: the frames' indices and fitted log exposures (each fit has its own offset).
        self._exposure_fits: list[tuple[NDArray[np.intp], NDArray[np.float64]]] = []

    @property
    def converged(self) -> bool:
        """Whether the estimate has converged (and frames are corrected)."""
        return self.converged_at is not None

    @property
    def applied_gamma(self) -> float | None:
        """The ``γ̂`` of :attr:`applied_response` (``None``: the frames are as recorded)."""
        return None if self.applied_response is None else self.applied_response.gamma

    @property
    def response_applied(self) -> bool:
        """Whether :meth:`linearize` was called: :meth:`correct` then expects linearised frames."""
        return self.applied_gamma is not None

    def add(self, index: int, image: NDArray[np.float32], exposure_ms: float | None = None) -> None:
        """Keeps frame ``index`` (raw, as recorded) and its reported exposure for later fits.

        Raises:
            ValueError: An image that is not ``(height, width)``, or a non-positive exposure.
        """
        if image.shape != (self.height, self.width):
            raise ValueError(
                f"expected a ({self.height}, {self.width}) frame, got {tuple(image.shape)}"
            )
        if exposure_ms is not None and not (math.isfinite(exposure_ms) and exposure_ms > 0):
            raise ValueError(f"frame {index}: expected a positive exposure, got {exposure_ms}")
        if self.converged and not self.refining:
            return
        self._frames[index] = _blurred(image, DEFAULT_BLUR_SIGMA)
        self._exposures_ms[index] = exposure_ms
        while len(self._frames) > self.max_frames:
            self._frames.popitem(last=False)

    def update(self, odometry: Any, index: int) -> bool:
        """After frame ``index`` was tracked: refit when due; returns whether the odometry
        should start again (see the class docstring)."""
        if self.converged and not self.refining:
            return False
        self._since_fit += 1
        if self._since_fit < self.refit_every or not odometry.is_initialized:
            return False
        self._since_fit = 0
        rows, _, poses = odometry.trajectory()
        segments = np.asarray(odometry.trajectory_segments())
        current = segments == odometry.segment
        pose_of = {int(i): p for i, p, c in zip(rows, poses, current, strict=True) if c}
        indices = [i for i in self._frames if i in pose_of]
        frames = [(self._frames[i], pose_of[i]) for i in indices]
        if len(frames) < 2:
            return False
        obs = vignette_observations(
            frames, np.asarray(odometry.points(), dtype=np.float64), self.k_matrix, blurred=True
        )
        if len(obs) < self.min_observations:
            return False
        previous, fit = self._last_fit, fit_vignette(obs)
        self._last_fit = fit
        self.fits += 1
        fitted = np.asarray(indices, dtype=np.intp)[list(fit.exposure_frames)]
        self._exposure_fits.append((fitted, np.asarray(fit.log_exposures)))
        if not self.refining:
            self.estimate = fit
        if previous is None or fit.max_difference(previous) >= self.tolerance:
            return False
        self._frames.clear()
        if self.refining:
            return self._refined(index)
        self.converged_at = index
        self._correction = self._inverse_image(fit)
        self.response = self.first_response = self._fit_response(1.0)
        return True

    def _refined(self, index: int) -> bool:
        """The refit converged: the response from the linearised frames, composed with the
        one they were linearised with; whether it moved enough to start again."""
        applied = self.applied_gamma
        assert applied is not None  # refining starts at linearize
        self.refining = False
        self.refined_at = index
        refined = self.refit_response = self._fit_response(applied)
        if refined.gamma is None:
            return False  # keep the first estimate; refit_response says why
        self.response = refined
        return abs(refined.gamma - applied) > self.restart_tolerance

    def _inverse_image(self, estimate: VignetteEstimate) -> NDArray[np.float32]:
        return (1.0 / estimate.image(self.width, self.height)).astype(np.float32)

    def _fit_response(self, linearized_with: float) -> ResponseEstimate:
        """The response from every fit's exposures (of this phase), each frame taken from the
        last fit that saw it (so no frame counts twice), against the reported exposures."""
        latest: dict[int, tuple[int, float]] = {}
        for group, (indices, log_e) in enumerate(self._exposure_fits):
            for i, e in zip(indices.tolist(), log_e.tolist(), strict=True):
                latest[i] = (group, e)
        reported = {i: self._exposures_ms.get(i) for i in latest}
        if any(t is None for t in reported.values()):
            return fit_gamma_response(np.zeros(0), None)
        order = sorted(latest)
        return fit_gamma_response(
            np.array([latest[i][1] for i in order]),
            np.array([reported[i] for i in order], dtype=np.float64),
            np.array([latest[i][0] for i in order]),
            linearized_with=linearized_with,
        )

    @property
    def vignette(self) -> VignetteEstimate | None:
        """The vignette in the domain of the frames :meth:`correct` is given: the fit on the
        recorded frames (``V^(1/γ)`` on a gamma camera), raised to the ``γ̂`` applied once
        :meth:`linearize` was called (``V``)."""
        if self.estimate is None or self.applied_gamma is None:
            return self.estimate
        return self.estimate.raised(self.applied_gamma)

    def linearize(self) -> NDArray[np.float32] | None:
        """Switches :meth:`correct` to linearised frames, when the response was estimated.

        The caller must from now on feed frames linearised with the returned inverse
        response (``G⁻¹``, 256 values: :class:`srvo.data.photometric.PhotometricCalibration`
        applies it, to the raw frames); :meth:`correct` divides them by the vignette raised to
        ``γ̂``. The first call also starts the refit on those frames. Returns ``None`` (and
        changes nothing) before convergence or when the response is unobservable.
        """
        if not self.converged or self.response is None or self.response.gamma is None:
            return None
        if self.applied_gamma is None:  # refit on the linearised frames to come
            self.refining = True
            self._since_fit = 0
            self._last_fit = None
            self._exposure_fits = []  # (no frames kept: cleared at convergence)
        self.applied_response = self.response
        vignette = self.vignette
        assert vignette is not None  # converged
        self._correction = self._inverse_image(vignette)
        return self.response.inverse_response()

    def correct(self, image: NDArray[np.float32]) -> NDArray[np.float32]:
        """``image`` divided by the estimate once converged (unchanged before)."""
        if self._correction is None:
            return image
        return np.asarray(image * self._correction, dtype=np.float32)


def write_vignette_estimate(
    path: str | Path, estimate: VignetteEstimate, width: int, height: int
) -> None:
    """Writes ``estimate`` at ``width``×``height`` as ``vignette.png`` does (16-bit, atomically).

    The image is scaled so that its brightest pixel is 1 (a vignette file's convention).

    Raises:
        ValueError: A non-positive size or a non-finite estimate.
    """
    import cv2

    from srvo.outputs import atomic_write_bytes

    image = estimate.image(width, height).astype(np.float64)
    if not np.all(np.isfinite(image)) or image.min() <= 0:
        raise ValueError(f"the estimate is not a vignette (values {image.min()}..{image.max()})")
    image /= image.max()
    ok, data = cv2.imencode(".png", np.round(image * 65535.0).astype(np.uint16))
    if not ok:
        raise OSError(f"could not encode {path}")
    atomic_write_bytes(path, data.tobytes())
