"""Trajectory figures: top view, 3D view and error over time.

Uses matplotlib's object API only (:class:`matplotlib.figure.Figure` and ``Figure.savefig``),
never ``pyplot`` or ``matplotlib.use()``, so it works headless and leaves the caller's
backend alone.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Literal, Protocol, cast

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from srvo.eval.metrics import AteResult

__all__ = [
    "Axes3DLike",
    "TopViewPlane",
    "ate_figure",
    "plot_error_over_time",
    "plot_top_view",
    "plot_trajectory_3d",
    "save_ate_plot",
    "trajectory_figure",
]

TopViewPlane = Literal["xy", "xz", "yz"]
"""World axes shown in the top view."""

Float64Array = NDArray[np.float64]


class Axes3DLike(Protocol):
    """The part of ``mpl_toolkits.mplot3d.Axes3D`` used here (that module ships no types)."""

    def plot(
        self,
        xs: Float64Array,
        ys: Float64Array,
        zs: Float64Array,
        **kwargs: str | float,
    ) -> object:
        """Draws a 3D line."""

    def set_xlim(self, left: float, right: float) -> object:
        """Sets the x range."""

    def set_ylim(self, bottom: float, top: float) -> object:
        """Sets the y range."""

    def set_zlim(self, bottom: float, top: float) -> object:
        """Sets the z range."""

    def set_box_aspect(self, aspect: tuple[float, float, float]) -> None:
        """Sets the box edge ratios."""

    def set_xlabel(self, label: str) -> object:
        """Labels the x axis."""

    def set_ylabel(self, label: str) -> object:
        """Labels the y axis."""

    def set_zlabel(self, label: str) -> object:
        """Labels the z axis."""

    def set_title(self, label: str) -> object:
        """Sets the title."""

    def legend(self, **kwargs: str | float) -> object:
        """Adds a legend."""


_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
_GT_COLOR = "0.55"
_GT_LINESTYLE = "-"
_GT_LINEWIDTH = 3.0
_EST_LINEWIDTH = 1.2
_EST_COLORS = (
    "tab:blue",
    "tab:red",
    "tab:green",
    "tab:orange",
    "tab:purple",
    "tab:brown",
)
_DPI = 150


def _estimate_color(index: int) -> str:
    return _EST_COLORS[index % len(_EST_COLORS)]


def plot_top_view(
    ax: Axes,
    gt_positions: Float64Array,
    estimates: Mapping[str, Float64Array],
    *,
    plane: TopViewPlane = "xy",
    unit: str = "m",
) -> None:
    """Draws the ground truth and aligned estimates projected on a world plane.

    Args:
        ax: 2D axes to draw into.
        gt_positions: ``(n, 3)`` ground-truth positions.
        estimates: Label -> ``(k, 3)`` aligned estimated positions.
        plane: The two world axes shown (horizontal, vertical).
        unit: Unit for the axis labels.
    """
    h, v = (_AXIS_INDEX[c] for c in plane)
    ax.plot(
        gt_positions[:, h],
        gt_positions[:, v],
        color=_GT_COLOR,
        linestyle=_GT_LINESTYLE,
        linewidth=_GT_LINEWIDTH,
        label="ground truth",
    )
    for index, (label, positions) in enumerate(estimates.items()):
        ax.plot(positions[:, h], positions[:, v], color=_estimate_color(index), label=label)
    ax.plot(gt_positions[0, h], gt_positions[0, v], "ko", markersize=5, label="start")
    ax.set_xlabel(f"{plane[0]} ({unit})")
    ax.set_ylabel(f"{plane[1]} ({unit})")
    ax.set_title(f"top view ({plane})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def plot_trajectory_3d(
    ax: Axes3DLike,
    gt_positions: Float64Array,
    estimates: Mapping[str, Float64Array],
    *,
    unit: str = "m",
) -> None:
    """Draws the ground truth and aligned estimates in 3D with equal axis scales.

    Args:
        ax: 3D axes (``projection="3d"``).
        gt_positions: ``(n, 3)`` ground-truth positions.
        estimates: Label -> ``(k, 3)`` aligned estimated positions.
        unit: Unit for the axis labels.
    """
    ax.plot(
        gt_positions[:, 0],
        gt_positions[:, 1],
        gt_positions[:, 2],
        color=_GT_COLOR,
        linestyle=_GT_LINESTYLE,
        linewidth=_GT_LINEWIDTH,
        label="ground truth",
    )
    for index, (label, positions) in enumerate(estimates.items()):
        ax.plot(
            positions[:, 0],
            positions[:, 1],
            positions[:, 2],
            color=_estimate_color(index),
            linewidth=_EST_LINEWIDTH,
            label=label,
        )
    everything = np.vstack([gt_positions, *estimates.values()])
    centre = (everything.max(axis=0) + everything.min(axis=0)) / 2.0
    half = max(float(np.max(everything.max(axis=0) - everything.min(axis=0))) / 2.0, 1e-9)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_zlabel(f"z ({unit})")
    ax.set_title("3D view")
    ax.legend(loc="upper left", fontsize="small")


def plot_error_over_time(
    ax: Axes,
    timestamps_secs: Float64Array,
    errors: Mapping[str, Float64Array],
    *,
    ylabel: str = "position error (m)",
    unit: str = "m",
) -> None:
    """Draws per-pose errors against time since the first stamp, with each RMSE dashed.

    Args:
        ax: 2D axes to draw into.
        timestamps_secs: ``(k,)`` timestamps of the errors (shared by all series).
        errors: Label -> ``(k,)`` errors.
        ylabel: Y-axis label with unit.
        unit: Unit printed with each RMSE in the legend.
    """
    time = timestamps_secs - timestamps_secs[0]
    for index, (label, values) in enumerate(errors.items()):
        color = _estimate_color(index)
        rmse = float(np.sqrt(np.mean(values**2)))
        ax.plot(time, values, color=color, marker=".", markersize=3, label=label)
        ax.axhline(rmse, color=color, linestyle=":", label=f"RMSE {rmse:.4g} {unit}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title("error over time")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def trajectory_figure(
    gt_positions: Float64Array,
    estimates: Mapping[str, Float64Array],
    *,
    plane: TopViewPlane = "xy",
    title: str | None = None,
) -> Figure:
    """A two-panel paper-style figure: top view and 3D view of GT and aligned estimates.

    Args:
        gt_positions: ``(n, 3)`` ground-truth positions.
        estimates: Label -> ``(k, 3)`` aligned estimated positions.
        plane: World axes of the top view.
        title: Optional figure title.

    Returns:
        The figure; save it with ``fig.savefig(path)``.
    """
    fig = Figure(figsize=(11.0, 5.0), layout="constrained")
    plot_top_view(fig.add_subplot(1, 2, 1), gt_positions, estimates, plane=plane)
    ax3d = cast(Axes3DLike, fig.add_subplot(1, 2, 2, projection="3d"))
    plot_trajectory_3d(ax3d, gt_positions, estimates)
    if title:
        fig.suptitle(title)
    return fig


def ate_figure(
    result: AteResult,
    *,
    gt_positions: Float64Array | None = None,
    label: str = "estimate (aligned)",
    plane: TopViewPlane = "xy",
    title: str | None = None,
) -> Figure:
    """A three-panel figure of an ATE result: top view, 3D view and error over time.

    Args:
        result: The ATE result (matched GT and aligned estimated positions).
        gt_positions: ``(n, 3)`` full ground-truth path to draw; by default only the
            ground-truth positions matched to the estimate.
        label: Legend label of the estimate.
        plane: World axes of the top view.
        title: Figure title; by default the method, RMSE, scale and pair count.

    Returns:
        The figure.
    """
    if title is None:
        title = (
            f"ATE ({result.alignment.method} alignment): RMSE {result.rmse:.6f} m, "
            f"scale {result.alignment.scale:.6f}, {result.pairs} pairs"
        )
    estimates = {label: result.est_positions}
    gt = result.gt_positions if gt_positions is None else gt_positions
    fig = Figure(figsize=(16.0, 5.0), layout="constrained")
    plot_top_view(fig.add_subplot(1, 3, 1), gt, estimates, plane=plane)
    ax3d = cast(Axes3DLike, fig.add_subplot(1, 3, 2, projection="3d"))
    plot_trajectory_3d(ax3d, gt, estimates)
    plot_error_over_time(fig.add_subplot(1, 3, 3), result.timestamps_secs, {label: result.errors})
    fig.suptitle(title)
    return fig


def save_ate_plot(
    result: AteResult,
    path: str | Path,
    *,
    gt_positions: Float64Array | None = None,
    label: str = "estimate (aligned)",
    plane: TopViewPlane = "xy",
    title: str | None = None,
) -> Path:
    """Saves :func:`ate_figure` of ``result`` to ``path`` (format from the suffix, e.g. PNG).

    Args:
        result: The ATE result.
        path: Output file.
        gt_positions: ``(n, 3)`` full ground-truth path to draw (default: matched poses only).
        label: Legend label of the estimate.
        plane: World axes of the top view.
        title: Figure title (default: method, RMSE, scale, pairs).

    Returns:
        The path written.
    """
    path = Path(path)
    fig = ate_figure(result, gt_positions=gt_positions, label=label, plane=plane, title=title)
    fig.savefig(path, dpi=_DPI)
    return path
