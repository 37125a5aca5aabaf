"""Online estimate of a gamma camera response from the online vignette's exposures.

:class:`srvo.vignetting.OnlineVignette` fits ``log I_ij = log e_i + log L_j + a(r)`` to the map's
points and gets, as a nuisance, every frame's exposure ``log e_i`` up to one constant per fit.
On a camera whose response is ``I = 255·(E/255)^(1/γ)`` (``E = t_i·V·L``) the same model holds
exactly with ``log e_i = (1/γ)·log t_i + c``, ``a(r) = (1/γ)·log V(r)`` and the radiances
raised likewise, so regressing the fitted ``log e_i`` on the true ``log t_i`` from ``times.txt``
estimates ``1/γ`` (:func:`fit_gamma_response`). Frames are then linearised with
``G⁻¹[k] = 255·(k/255)^γ̂`` (:meth:`ResponseEstimate.inverse_response`, what ``pcalib.txt``
holds; the data layer applies it, :class:`srvo.data.photometric.PhotometricCalibration`), and
the vignette fitted on the recorded frames, ``V^(1/γ)``, becomes ``V`` when raised to ``γ̂``
(:meth:`srvo.vignetting.VignetteEstimate.raised`).

Why it matters: without ``pcalib.txt`` the engine ties its affine brightness to the exposure
ratio from ``times.txt``, ``t_i / t_j``, while the recorded frames change by
``(t_i / t_j)^(1/γ)``; linearising makes that prior right.

Unobservable. Without exposures the response cannot be estimated this way: with ``E`` unknown,
``E^(1/γ)`` for any γ is matched by other exposures and radiances (the exponential ambiguity of
radiometric self-calibration, Grossberg and Nayar 2003). Nor when the exposures vary too
little: the slope's standard error is ``σ_e / (s_t·√n)`` for a per-frame exposure noise
``σ_e``, an exposure spread ``s_t`` (standard deviation of ``log t`` within a fit) over ``n``
frames. :data:`MAX_SLOPE_STDERR` bounds it (as the standard error of ``1/γ``, on a refit too),
and :data:`MIN_LOG_EXPOSURE_SPREAD` refuses, whatever the fit says, a spread under 1 %: with
the largest per-frame noise measured on the ``hard`` suite (``σ_e`` = 0.18 %) and the 20 frames
of an early convergence, that is where the standard error reaches the bound, and the floor
keeps it when a fit's residual scale comes out too small (exposures constant but for rounding,
an exact-looking fit). The ``mild`` camera's 1 % gain jitter alone sits at the floor; its drift
takes the hard suite's runs to 1.1-3.1 %.

Refinement. The first fit is biased low (toward 1): its frames were tracked, before the
response was known, under the engine's exposure prior ``t_i / t_j`` for frames that change by
``(t_i / t_j)^(1/γ)``, and the geometry that prior bends moves the points onto intensities that
agree with it. Measured on the ``hard`` suite's 12 ``mild`` runs (``bench/results/
vo_response.md``): with the same fit on the same recorded frames, tracking them without
exposures (no prior) takes the median γ̂ from 1.71 to 1.85, tracking them truly linearised
to 1.83; so it is the tracked geometry, not the fit. The fix is a second fit on the replay,
whose frames are linearised with the first ``γ̂₁``: they read
``255·(I/255)^γ̂₁ = 255·(E/255)^(γ̂₁/γ)``, so the fit's slope is ``γ̂₁/γ`` (and its vignette
``V^(γ̂₁/γ)``), and ``γ̂₂ = γ̂₁ / slope`` (``linearized_with`` of
:func:`fit_gamma_response`). Tracked with a nearly right prior, that fit's pull is a few
percent of a gap that is now a few percent. When ``γ̂₂`` differs from ``γ̂₁`` by more than
:data:`RESTART_TOLERANCE` the run starts once more, linearised with ``γ̂₂``
(:class:`srvo.vignetting.OnlineVignette`).

Why a gamma and not a free curve: see :data:`PARAMETRIC_MODEL`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MAX_SLOPE_STDERR",
    "MIN_FRAMES",
    "MIN_LOG_EXPOSURE_SPREAD",
    "PARAMETRIC_MODEL",
    "RESTART_TOLERANCE",
    "ResponseEstimate",
    "fit_gamma_response",
    "group_means",
    "huber_weights",
    "write_response_estimate",
]

PARAMETRIC_MODEL = "I = 255 (E/255)^(1/gamma)"
"""The response model fitted: one parameter.

Why not a free curve (Bergmann et al.'s EMoR basis): the exposures of a run span what auto
exposure does, ±0.25 stops on the ``mild`` camera, and over that range the exposure estimates
constrain ``d log I / d log E`` averaged over the sampled intensities, one number; the
curvature a second basis function would carry is far below their noise. And it suffices: our
camera model's response is a gamma (:func:`srvo.data.camera_model.sensor.quantize`), and
on the ``hard`` suite's ``mild`` inputs (12 runs, ``bench/results/vo_response.md``) the
per-frame residuals of the line fit are 0.04-0.18 % (robust σ of ``log e``), the exposure
estimates' own noise level, with nothing systematic left for a second parameter to explain.
What limited the first ``γ̂`` is a bias of the data, not the model (the tracked geometry, see
the module docstring), removed by the refit on the linearised replay.
"""

MIN_FRAMES = 10
"""Frames with an exposure estimate needed for a fit."""

MIN_LOG_EXPOSURE_SPREAD = 0.01
"""Exposures whose ``log t`` varies less than this (1 %, standard deviation within the fits)
are refused as constant, whatever the fit says."""

MAX_SLOPE_STDERR = 0.05
"""The fitted ``1/γ`` must have a standard error below this (about ±9 % on γ = 1.8).

What is bounded is the standard error of ``1/γ`` itself, ``se(slope) / linearized_with``: the
slope of a fit on frames linearised with ``γ̂₁`` is ``γ̂₁/γ`` and its standard error ``γ̂₁``
times that of ``1/γ``, so the bound means the same on the first fit and on the refit (a fit on
``γ̂₁·log e`` is refused or accepted as the fit on ``log e`` is)."""

RESTART_TOLERANCE = 0.05
"""Start the run once more, linearised with the refined ``γ̂₂``, when it differs from the
first ``γ̂₁`` by more than this (about the first fit's median standard error on the ``hard``
suite, see ``bench/results/vo_response.md``)."""

_SLOPE_RANGE = (0.25, 2.0)  # 1/γ: γ from 0.5 to 4, what cameras have
HUBER_K = 1.345
"""Huber threshold in robust standard deviations (95 % efficiency on Gaussian residuals); also
the online vignette's fit (:func:`srvo.vignetting.fit_vignette`)."""
MAD_TO_SIGMA = 1.4826
"""Median absolute deviation to standard deviation, for Gaussian residuals."""


@dataclass(frozen=True)
class ResponseEstimate:
    """A fitted gamma response, or why none could be fitted.

    Attributes:
        gamma: ``γ̂`` of ``I = 255·(E/255)^(1/γ)``, or ``None`` when unobservable.
        reason: Why the response is unobservable (``None`` when ``gamma`` is set).
        slope: The fitted slope of ``log e`` on ``log t`` (NaN when no fit was made):
            ``linearized_with / γ``.
        slope_stderr: Its robust standard error (NaN when no fit was made).
        frames: Frames with both an exposure estimate and a reported exposure.
        log_exposure_spread: Standard deviation of ``log t`` within the fits.
        residual_scale: Robust standard deviation of the per-frame residuals (log units).
    """

    gamma: float | None
    reason: str | None = None
    slope: float = math.nan
    slope_stderr: float = math.nan
    frames: int = 0
    log_exposure_spread: float = math.nan
    residual_scale: float = math.nan
    linearized_with: float = 1.0
    """The gamma the fitted frames had been linearised with (1: as recorded)."""

    @property
    def observable(self) -> bool:
        """Whether a response was estimated."""
        return self.gamma is not None

    @property
    def gamma_stderr(self) -> float:
        """The standard error of ``γ̂`` (``linearized_with · se(slope) / slope²``, the delta
        method); NaN without a fit or when the slope is 0 or not finite."""
        if not (math.isfinite(self.slope) and self.slope != 0.0):
            return math.nan
        return self.linearized_with * self.slope_stderr / self.slope**2

    def inverse_response(self) -> NDArray[np.float32]:
        """``G⁻¹[k] = 255·(k/255)^γ̂``, ``(256,)`` float32, what ``pcalib.txt`` holds
        (:func:`srvo.data.camera_model.sensor.inverse_response`).

        Raises:
            ValueError: The response is unobservable.
        """
        from srvo.data.camera_model.sensor import inverse_response

        if self.gamma is None:
            raise ValueError(f"no response estimate: {self.reason}")
        return inverse_response(self.gamma)

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready summary (non-finite values, e.g. without a fit, as ``None``)."""

        def finite(x: float) -> float | None:
            return x if math.isfinite(x) else None

        return {
            "model": PARAMETRIC_MODEL,
            "gamma": self.gamma,
            "reason": self.reason,
            "slope": finite(self.slope),
            "slope_stderr": finite(self.slope_stderr),
            "gamma_stderr": finite(self.gamma_stderr),
            "linearized_with": self.linearized_with,
            "frames": self.frames,
            "log_exposure_spread": finite(self.log_exposure_spread),
            "residual_scale": finite(self.residual_scale),
        }


def group_means(
    x: NDArray[np.float64], w: NDArray[np.float64], groups: NDArray[np.intp], n: int
) -> NDArray[np.float64]:
    """The ``w``-weighted mean of ``x`` over each of the ``n`` groups (0 for an empty one)."""
    means: NDArray[np.float64] = np.bincount(groups, w * x, n) / np.maximum(
        np.bincount(groups, w, n), 1e-12
    )
    return means


def huber_weights(
    residual: NDArray[np.float64], *, min_threshold: float, min_residual: float
) -> tuple[NDArray[np.float64], float]:
    """Huber weights of ``residual`` with the threshold :data:`HUBER_K` robust standard
    deviations (the median absolute residual's), and that robust scale."""
    scale = MAD_TO_SIGMA * float(np.median(np.abs(residual)))
    threshold = max(HUBER_K * scale, min_threshold)
    weights: NDArray[np.float64] = np.minimum(
        1.0, threshold / np.maximum(np.abs(residual), min_residual)
    )
    return weights, scale


def _group_centred(x: NDArray[np.float64], w: NDArray[np.float64], g: NDArray[np.intp]) -> Any:
    return x - group_means(x, w, g, int(g.max()) + 1)[g]


def fit_gamma_response(
    log_exposure_estimates: NDArray[np.floating],
    exposures_ms: NDArray[np.floating] | None,
    groups: NDArray[np.integer] | None = None,
    *,
    linearized_with: float = 1.0,
    iterations: int = 10,
) -> ResponseEstimate:
    """Robust line fit of the fitted ``log e_i`` against ``log t_i``: its slope is
    ``linearized_with / γ``.

    Every group (one vignette fit) has its own intercept, since each fit fixes its exposures
    only up to a constant. Huber-weighted least squares, the threshold scaled by the median
    absolute residual, so a frame whose exposure the fit got wrong (a brief occlusion, a
    badly tracked frame) is down-weighted.

    Args:
        log_exposure_estimates: ``(n,)`` fitted ``log e_i``.
        exposures_ms: ``(n,)`` the same frames' exposures from ``times.txt``, or ``None`` when
            it reports none.
        groups: ``(n,)`` the fit each estimate comes from (``None``: one fit).
        linearized_with: The gamma the frames behind the estimates had been linearised with
            (``255·(I/255)^linearized_with``; 1: as recorded); ``γ̂`` is the composition.
        iterations: Reweighting passes.

    Returns:
        The estimate; ``gamma`` is ``None`` with the ``reason`` when the response is
        unobservable (no exposures, too few frames, exposures that vary too little, a
        ``1/γ`` whose standard error is not below :data:`MAX_SLOPE_STDERR`, or one outside what
        cameras have), each with its own message.

    Raises:
        ValueError: Arrays of different lengths, non-finite estimates or non-positive
            exposures, ``iterations`` below 1 or a non-positive ``linearized_with``.
    """
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    if not (math.isfinite(linearized_with) and linearized_with > 0):
        raise ValueError(f"linearized_with must be positive, got {linearized_with}")
    if exposures_ms is None:
        return ResponseEstimate(
            None,
            "times.txt reports no exposures: a gamma response is unobservable without them "
            "(any gamma fits as well with other exposures and radiances)",
        )
    y = np.asarray(log_exposure_estimates, dtype=np.float64).reshape(-1)
    t = np.asarray(exposures_ms, dtype=np.float64).reshape(-1)
    g = (
        np.zeros(len(y), dtype=np.intp)
        if groups is None
        else np.unique(np.asarray(groups).reshape(-1), return_inverse=True)[1].astype(np.intp)
    )
    if not len(y) == len(t) == len(g):
        raise ValueError(
            f"expected as many estimates, exposures and groups, got {len(y)}, {len(t)}, {len(g)}"
        )
    if not np.all(np.isfinite(y)):
        raise ValueError("the exposure estimates must be finite")
    if not np.all(np.isfinite(t) & (t > 0)):
        raise ValueError("the exposures must be finite and positive")
    n = len(y)
    if n < MIN_FRAMES:
        return ResponseEstimate(
            None, f"{n} frames with an exposure estimate; the fit needs {MIN_FRAMES}", frames=n
        )
    weights = np.ones(n)
    x = _group_centred(np.log(t), weights, g)
    spread = float(np.sqrt(np.mean(x**2)))
    if spread < MIN_LOG_EXPOSURE_SPREAD:
        return ResponseEstimate(
            None,
            f"the exposures vary too little (log-exposure spread {spread:.4f}, "
            f"need {MIN_LOG_EXPOSURE_SPREAD})",
            frames=n,
            log_exposure_spread=spread,
        )
    slope = math.nan
    scale = math.nan
    stderr = math.nan
    for _ in range(iterations):
        xc = _group_centred(np.log(t), weights, g)
        yc = _group_centred(y, weights, g)
        sxx = float(np.sum(weights * xc**2))
        slope = float(np.sum(weights * xc * yc)) / sxx
        residual = yc - slope * xc
        weights, scale = huber_weights(residual, min_threshold=1e-12, min_residual=1e-15)
        # The robust scale, not the weighted residuals: down-weighted frames would inflate it.
        stderr = scale / math.sqrt(sxx)
    common = {
        "slope": slope,
        "slope_stderr": stderr,
        "frames": n,
        "log_exposure_spread": spread,
        "residual_scale": scale,
        "linearized_with": linearized_with,
    }
    # The standard error of 1/γ (the slope over linearized_with), what the bound is on.
    inverse_stderr = stderr / linearized_with
    if not inverse_stderr < MAX_SLOPE_STDERR:
        return ResponseEstimate(
            None,
            f"the fitted slope is too uncertain: 1/gamma = {slope / linearized_with:.3f} +- "
            f"{inverse_stderr:.3f}, need a standard error below {MAX_SLOPE_STDERR} (from a "
            f"log-exposure spread of {spread:.4f} and a residual scale of {scale:.4f})",
            **common,  # type: ignore[arg-type]
        )
    low, high = _SLOPE_RANGE
    if not low <= slope / linearized_with <= high:
        return ResponseEstimate(
            None,
            f"1/gamma = {slope / linearized_with:.3f} is outside [{low}, {high}]: not a camera "
            "response "
            "(are the exposures in times.txt those of the frames?)",
            **common,  # type: ignore[arg-type]
        )
    return ResponseEstimate(linearized_with / slope, **common)  # type: ignore[arg-type]


def write_response_estimate(path: str | Path, estimate: ResponseEstimate) -> None:
    """Writes ``estimate`` as ``pcalib.txt`` does (256 inverse-response values, atomically).

    Raises:
        ValueError: The response is unobservable.
    """
    from srvo.data.photometric import pcalib_text
    from srvo.outputs import atomic_write_text

    atomic_write_text(path, pcalib_text(estimate.inverse_response()))
