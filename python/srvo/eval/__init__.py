"""Trajectory evaluation: TUM files, association, alignment, ATE/RPE/drift metrics and plots;
segmented runs (every segment Sim(3)-aligned on its own) in :mod:`srvo.eval.segments`.

Pure Python + numpy (matplotlib for :mod:`srvo.eval.plots`, imported on demand). The numbers
match evo 1.38 (``evo_ape`` / ``evo_rpe``) and the TUM monoVO evaluation code; evo itself is
only a test dependency.

Examples:
    >>> from srvo.eval import ate, read_tum  # doctest: +SKIP
    >>> result = ate(read_tum("gt.tum"), read_tum("est.tum"), align_method="sim3")  # doctest: +SKIP
    >>> result.rmse, result.alignment.scale, result.pairs  # doctest: +SKIP
"""

from __future__ import annotations

from srvo.eval.align import ALIGN_METHODS, Alignment, AlignMethod, align
from srvo.eval.associate import (
    EVO_MAX_DIFF_SECS,
    MONOVO_MAX_DIFF_SECS,
    Association,
    associate,
    associate_every,
)
from srvo.eval.errors import AlignmentError, AssociationError, TrajectoryFormatError
from srvo.eval.metrics import (
    DEFAULT_MIN_COMPLETENESS,
    AteResult,
    DriftResult,
    ErrorStats,
    RpeResult,
    ate,
    completeness,
    error_stats,
    is_failed,
    monovo_drift,
    ranking_key,
    rpe,
)
from srvo.eval.segments import (
    SEGMENTS_HEADER,
    SegmentedAteResult,
    read_segments,
    segmented_ate,
    segments_path,
    write_segments,
)
from srvo.eval.trajectory import (
    TUM_HEADER,
    GroundTruthSync,
    Trajectory,
    path_length,
    read_groundtruth_sync,
    read_tum,
    write_tum,
)

__all__ = [
    "ALIGN_METHODS",
    "DEFAULT_MIN_COMPLETENESS",
    "EVO_MAX_DIFF_SECS",
    "MONOVO_MAX_DIFF_SECS",
    "SEGMENTS_HEADER",
    "TUM_HEADER",
    "AlignMethod",
    "Alignment",
    "AlignmentError",
    "Association",
    "AssociationError",
    "AteResult",
    "DriftResult",
    "ErrorStats",
    "GroundTruthSync",
    "RpeResult",
    "SegmentedAteResult",
    "Trajectory",
    "TrajectoryFormatError",
    "align",
    "associate",
    "associate_every",
    "ate",
    "completeness",
    "error_stats",
    "is_failed",
    "monovo_drift",
    "path_length",
    "ranking_key",
    "read_groundtruth_sync",
    "read_segments",
    "read_tum",
    "rpe",
    "segmented_ate",
    "segments_path",
    "write_segments",
    "write_tum",
]
