r"""Similarity alignment of an estimated trajectory to the ground truth.

All methods map an estimated position ``p`` to ``scale * rotation @ p + translation`` and,
except ``none``, share the rotation: with centred positions ``gt'_i = gt_i - mean(gt)`` and
``est'_i = est_i - mean(est)``, the cross-covariance ``C = 1/n sum_i gt'_i est'_i^T`` has the SVD
``C = U D V^T`` and ``R = U S V^T`` with ``S = diag(1, 1, det(U) det(V))`` (Umeyama 1991; the
sign guard keeps ``R`` a rotation). Methods:

``sim3``
    Umeyama with scale, as ``evo_ape -as`` and the TUM monoVO ``AlignSimEfficient.m``:
    ``s = trace(D S) / (1/n sum_i ||est'_i||^2)``, the least-squares optimum.
``se3``
    Umeyama without scale (``evo_ape -a``, the TUM ``evaluate_ate.py``): ``s = 1``.
``paper``
    The reference paper's Eq. 1-4: the same rotation (Eq. 1, ``R = U V'``; Eq. 2 centres the
    points) and the scale of Eq. 3, ``s = sum_i ||gt'_i|| / sum_i ||est'_i||``, a ratio of mean
    distances from the centroids that does not depend on ``R``. It is not least squares, so its
    RMSE is never below ``sim3``'s. Eq. 1 as written has no sign guard; the guard changes
    ``R`` only when ``U V'`` is a reflection, which is not a valid camera alignment.
``none``
    Identity.

The translation is ``mean(gt) - s R mean(est)`` for every method but ``none``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from srvo.eval.errors import AlignmentError
from srvo.eval.trajectory import Trajectory, rotation_matrices_from_quaternions_xyzw

__all__ = [
    "ALIGN_METHODS",
    "MIN_ALIGNMENT_POSES",
    "AlignMethod",
    "Alignment",
    "align",
    "quaternions_xyzw_from_rotation_matrices",
]

AlignMethod = Literal["paper", "sim3", "se3", "none"]
"""Name of an alignment method, see the module docstring."""

ALIGN_METHODS: tuple[AlignMethod, ...] = get_args(AlignMethod)
"""All alignment method names."""

MIN_ALIGNMENT_POSES = 3
"""Fewest matched positions for an alignment other than ``none``."""

_MIN_COVARIANCE_RANK = 2

Float64Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Alignment:
    """A similarity transform ``gt_from_est``: ``p_gt ~ scale * rotation @ p_est + translation``.

    Attributes:
        method: How the transform was estimated.
        rotation: ``(3, 3)`` rotation matrix.
        translation: ``(3,)`` translation, in ground-truth units.
        scale: Positive scale factor from estimate to ground-truth units.
    """

    method: AlignMethod
    rotation: Float64Array
    translation: Float64Array
    scale: float

    def apply_to_positions(self, positions: Float64Array) -> Float64Array:
        """Maps ``(n, 3)`` estimated positions into the ground-truth frame."""
        result: Float64Array = self.scale * positions @ self.rotation.T + self.translation
        return result

    def apply(self, trajectory: Trajectory) -> Trajectory:
        """Maps a whole trajectory (positions and orientations) into the ground-truth frame."""
        rotations = self.rotation @ rotation_matrices_from_quaternions_xyzw(
            trajectory.quaternions_xyzw
        )
        return Trajectory(
            trajectory.timestamps_secs,
            self.apply_to_positions(trajectory.positions),
            quaternions_xyzw_from_rotation_matrices(rotations),
        )


def align(
    gt_positions: Float64Array,
    est_positions: Float64Array,
    method: AlignMethod = "sim3",
) -> Alignment:
    """Estimates the transform that maps estimated positions onto the ground truth.

    Args:
        gt_positions: ``(n, 3)`` ground-truth positions.
        est_positions: ``(n, 3)`` estimated positions, pairwise with ``gt_positions``.
        method: ``"sim3"``, ``"se3"``, ``"paper"`` or ``"none"`` (module docstring).

    Returns:
        The alignment.

    Raises:
        ValueError: On an unknown method or mismatched shapes.
        AlignmentError: For fewer than :data:`MIN_ALIGNMENT_POSES` positions, or identical or
            collinear positions (cross-covariance rank < 2).

    Examples:
        >>> est = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
        >>> result = align(2.0 * est + 1.0, est, "sim3")
        >>> round(result.scale, 12), result.translation.round(12).tolist()
        (2.0, [1.0, 1.0, 1.0])
    """
    if method not in ALIGN_METHODS:
        raise ValueError(f"unknown alignment method {method!r}, expected one of {ALIGN_METHODS}")
    gt = np.asarray(gt_positions, dtype=np.float64)
    est = np.asarray(est_positions, dtype=np.float64)
    if gt.shape != est.shape or gt.ndim != 2 or gt.shape[1] != 3:
        raise ValueError(
            f"expected two (n, 3) position arrays of equal shape, got {gt.shape} and {est.shape}"
        )
    if method == "none":
        return Alignment(method, np.eye(3), np.zeros(3), 1.0)
    count = len(gt)
    if count < MIN_ALIGNMENT_POSES:
        raise AlignmentError(
            f"{method} alignment needs at least {MIN_ALIGNMENT_POSES} matched poses, got {count}"
        )
    gt_mean = gt.mean(axis=0)
    est_mean = est.mean(axis=0)
    gt_centred = gt - gt_mean
    est_centred = est - est_mean
    covariance = gt_centred.T @ est_centred / count
    rank = int(np.linalg.matrix_rank(covariance))
    if rank < _MIN_COVARIANCE_RANK:
        raise AlignmentError(
            f"degenerate {method} alignment: the cross-covariance of the {count} centred "
            f"positions has rank {rank} < {_MIN_COVARIANCE_RANK} (positions identical or collinear)"
        )
    u, singular_values, vt = np.linalg.svd(covariance)
    signs = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        signs[2] = -1.0
    rotation = (u * signs) @ vt
    if method == "sim3":
        est_variance = float(np.sum(est_centred**2)) / count
        scale = float(singular_values @ signs) / est_variance
    elif method == "paper":
        scale = float(np.sum(np.linalg.norm(gt_centred, axis=1))) / float(
            np.sum(np.linalg.norm(est_centred, axis=1))
        )
    else:
        scale = 1.0
    translation = gt_mean - scale * rotation @ est_mean
    return Alignment(method, rotation, translation, scale)


def quaternions_xyzw_from_rotation_matrices(rotations: Float64Array) -> Float64Array:
    """Converts ``(n, 3, 3)`` rotation matrices to ``(n, 4)`` unit quaternions ``xyzw``.

    Uses the numerically stable branch on the largest of ``w, x, y, z`` for each matrix.
    """
    m = rotations
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    candidates = np.stack(
        (
            1.0 + 2.0 * m[:, 0, 0] - trace,
            1.0 + 2.0 * m[:, 1, 1] - trace,
            1.0 + 2.0 * m[:, 2, 2] - trace,
            1.0 + trace,
        ),
        axis=1,
    )
    branch = np.argmax(candidates, axis=1)
    quats = np.empty((len(m), 4))
    for k in range(len(m)):
        r = m[k]
        b = int(branch[k])
        root = float(np.sqrt(max(candidates[k, b], 0.0)))
        half_inv = 0.5 / root
        if b == 3:
            quats[k] = (
                (r[2, 1] - r[1, 2]) * half_inv,
                (r[0, 2] - r[2, 0]) * half_inv,
                (r[1, 0] - r[0, 1]) * half_inv,
                0.5 * root,
            )
        elif b == 0:
            quats[k] = (
                0.5 * root,
                (r[0, 1] + r[1, 0]) * half_inv,
                (r[0, 2] + r[2, 0]) * half_inv,
                (r[2, 1] - r[1, 2]) * half_inv,
            )
        elif b == 1:
            quats[k] = (
                (r[0, 1] + r[1, 0]) * half_inv,
                0.5 * root,
                (r[1, 2] + r[2, 1]) * half_inv,
                (r[0, 2] - r[2, 0]) * half_inv,
            )
        else:
            quats[k] = (
                (r[0, 2] + r[2, 0]) * half_inv,
                (r[1, 2] + r[2, 1]) * half_inv,
                0.5 * root,
                (r[1, 0] - r[0, 1]) * half_inv,
            )
    result: Float64Array = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    return result
