"""The paper's qualitative figures, for the demo and the experiment reports.

- :func:`trajectory_panels`: one top view per method, estimate over ground truth (the paper's
  Fig. 6: HR, LR, bicubic, ..., proposed side by side), the ATE in each title, "lost" where a
  method has no poses.
- :func:`sr_crops_figure`: the ground-truth frame with a red box, then that box zoomed in each
  method's output (the paper's Fig. 5).

matplotlib's object API only (:class:`~matplotlib.figure.Figure`), never ``pyplot``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from numpy.typing import NDArray

__all__ = ["Crop", "PanelTrajectory", "sr_crops_figure", "textured_crop", "trajectory_panels"]

_COLORS = ("tab:red", "tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")


@dataclass(frozen=True)
class PanelTrajectory:
    """One panel of :func:`trajectory_panels`.

    Attributes:
        positions: ``(k, 3)`` aligned estimated positions (``None`` or empty: no poses).
        subtitle: Second title line (e.g. the ATE and completeness).
    """

    positions: NDArray[np.float64] | None
    subtitle: str = ""


def trajectory_panels(
    gt_positions: NDArray[np.float64],
    panels: Mapping[str, PanelTrajectory],
    *,
    plane: tuple[int, int] = (0, 1),
    title: str | None = None,
) -> Figure:
    """A row of top views, one per method, each estimate over the same ground truth.

    Args:
        gt_positions: ``(n, 3)`` ground-truth positions.
        panels: Method label -> its aligned trajectory.
        plane: World axes shown (default x, y: the ground plane of a z-up world).
        title: Figure title.
    """
    count = max(len(panels), 1)
    cols = min(count, 3)
    rows = (count + cols - 1) // cols
    fig = Figure(figsize=(4.2 * cols, 3.9 * rows), layout="constrained")
    h, v = plane
    names = "xyz"
    span = np.ptp(gt_positions, axis=0)
    pad = 0.15 * max(float(span[h]), float(span[v]), 1e-3)
    limits = (
        (gt_positions[:, h].min() - pad, gt_positions[:, h].max() + pad),
        (gt_positions[:, v].min() - pad, gt_positions[:, v].max() + pad),
    )
    for k, (label, panel) in enumerate(panels.items()):
        ax = fig.add_subplot(rows, cols, k + 1)
        ax.plot(
            gt_positions[:, h],
            gt_positions[:, v],
            color="0.45",
            linewidth=3.0,
            label="ground truth",
        )
        ax.plot(gt_positions[0, h], gt_positions[0, v], "ko", markersize=4)
        pos = panel.positions
        if pos is not None and len(pos):
            ax.plot(pos[:, h], pos[:, v], color=_COLORS[k % len(_COLORS)], label=label)
        else:
            ax.text(
                0.5,
                0.5,
                "no poses (never initialised)",
                transform=ax.transAxes,
                ha="center",
                color="tab:red",
            )
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
        ax.set_aspect("equal", adjustable="box")  # keep the ground truth's limits
        ax.set_title(f"({chr(ord('a') + k)}) {label}\n{panel.subtitle}", fontsize="medium")
        ax.set_xlabel(f"{names[h]} (m)")
        ax.set_ylabel(f"{names[v]} (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    if title:
        fig.suptitle(title)
    return fig


@dataclass(frozen=True)
class Crop:
    """A box in ground-truth pixels: left, top, width, height."""

    left: int
    top: int
    width: int
    height: int

    def scaled(self, sx: float, sy: float) -> Crop:
        """The same box in an image ``sx``, ``sy`` times the ground truth's size."""
        return Crop(
            round(self.left * sx),
            round(self.top * sy),
            max(1, round(self.width * sx)),
            max(1, round(self.height * sy)),
        )

    def cut(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The box's pixels."""
        return image[self.top : self.top + self.height, self.left : self.left + self.width]


def textured_crop(image: NDArray[np.uint8], width: int, height: int) -> Crop:
    """The ``width × height`` box (on a coarse grid) with the most gradient energy: where
    sharpness and noise show."""
    grad = np.abs(cv2.Sobel(image.astype(np.float32), cv2.CV_32F, 1, 0)) + np.abs(
        cv2.Sobel(image.astype(np.float32), cv2.CV_32F, 0, 1)
    )
    h, w = image.shape
    best, box = -1.0, Crop(0, 0, min(width, w), min(height, h))
    for top in range(0, max(h - height, 0) + 1, max(height // 4, 1)):
        for left in range(0, max(w - width, 0) + 1, max(width // 4, 1)):
            energy = float(grad[top : top + height, left : left + width].mean())
            if energy > best:
                best, box = energy, Crop(left, top, width, height)
    return box


def sr_crops_figure(
    truth: NDArray[np.uint8],
    outputs: Mapping[str, NDArray[np.uint8]],
    crop: Crop,
    *,
    title: str | None = None,
) -> Figure:
    """The ground truth with a red box, then the box in each output, zoomed (Fig. 5).

    Outputs of another size than ``truth`` (the LR frame) are cut at the scaled box and shown
    with nearest-neighbour pixels, so their resolution is visible as it is.
    """
    count = 1 + len(outputs)
    cols = min(count, 3)
    rows = (count + cols - 1) // cols
    fig = Figure(figsize=(4.4 * cols, 3.6 * rows), layout="constrained")
    ax = fig.add_subplot(rows, cols, 1)
    ax.imshow(truth, cmap="gray", vmin=0, vmax=255)
    ax.add_patch(
        Rectangle(
            (crop.left - 0.5, crop.top - 0.5),
            crop.width,
            crop.height,
            fill=False,
            edgecolor="red",
            linewidth=2,
        )
    )
    ax.set_title(f"ground truth {truth.shape[1]}x{truth.shape[0]}")
    ax.set_axis_off()
    th, tw = truth.shape
    for k, (label, image) in enumerate(outputs.items()):
        ih, iw = image.shape
        box = crop.scaled(iw / tw, ih / th)
        ax = fig.add_subplot(rows, cols, k + 2)
        ax.imshow(box.cut(image), cmap="gray", vmin=0, vmax=255, interpolation="nearest")
        ax.set_title(f"{label} ({iw}x{ih})")
        ax.set_axis_off()
    if title:
        fig.suptitle(title)
    return fig
