"""One grid cell of an experiment (sequence × resolution × method × repeat) and its execution.

A :class:`Cell` is plain data, so it travels to a Dask worker as it is; :func:`execute_cell`
runs it through :func:`srvo.pipeline.run` (nothing written but the cell's result) and stores
the result as ``CACHE/<key>.json`` (atomically). Every start of an execution appends the key to
``CACHE/executions.log`` (one ``O_APPEND`` write, safe across processes): the audit trail that
shows a resumed run did not recompute finished cells.

A result's ``status`` is

- ``"ok"``: scored, not failed;
- ``"failed"``: scored but failed by the completeness rule of :mod:`srvo.eval.metrics`
  (tracking lost or never initialised for more than a tenth of the frames) or not alignable;
  kept with its numbers and ``reason`` and ranked after every ``ok`` cell;
- ``"error"``: the cell could not run (e.g. a frame too small for the odometry's pyramid, a
  model that does not serve that scale); ``reason`` holds the message.

Each is a deterministic outcome of the inputs and is cached. A worker that dies mid-cell
returns nothing: the scheduler runs the cell again elsewhere.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from srvo.experiments.digest import key_of

__all__ = [
    "EXECUTIONS_LOG",
    "TIMING_FIELDS",
    "Cell",
    "adopt_unpinned_result",
    "execute_cell",
    "load_result",
]

EXECUTIONS_LOG = "executions.log"
"""Name of the audit log in the cache folder."""

TIMING_FIELDS = (
    "fps",
    "sr_ms",
    "vo_ms",
    "wall_secs",
    "seconds",
    "started",
    "worker",
    "fps_sr",
    "fps_odometry",
)
"""Result fields that depend on the machine and its load, not on the inputs."""


@dataclass(frozen=True)
class Cell:
    """One run of the grid.

    Attributes:
        experiment: ``"resolution"`` or ``"table2"``.
        sequence: Sequence name (report label).
        source: Folder the frames come from (not part of the key: its digest is).
        source_digest: :func:`~srvo.experiments.digest.folder_digest` of ``source``.
        input_size: ``(width, height)`` of the frames before SR (degraded on the fly to it).
        camera: Camera-model preset of the on-the-fly degradation.
        seed: Its seed.
        method: Row label (``"LR"``, ``"bicubic"``, a model label, ...).
        sr: SR method for :func:`srvo.pipeline.run` (``"none"``: none).
        sr_size: SR output size (``None`` without SR).
        model: ONNX file (not part of the key: ``model_digest`` is).
        model_digest: Digest of the model file used (shipped or given), if any.
        repeat: Repeat index.
        preset: Odometry preset.
        max_frames: Frames used (``None``: all).
        engine: :func:`~srvo.experiments.digest.engine_fingerprint`.
    """

    experiment: str
    sequence: str
    source: str
    source_digest: str
    input_size: tuple[int, int]
    camera: str
    seed: int
    method: str
    sr: str
    sr_size: tuple[int, int] | None
    model: str | None
    model_digest: str | None
    repeat: int
    preset: str
    max_frames: int | None
    engine: str
    noise: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        """Content hash of everything the result depends on (not of the paths)."""
        record = asdict(self)
        record.pop("source")
        record.pop("model")
        return key_of(record)

    def describe(self) -> str:
        """One line for logs and error messages."""
        size = f"{self.input_size[0]}x{self.input_size[1]}"
        return f"{self.sequence} {size} {self.method} #{self.repeat}"


def load_result(cache: Path, key: str) -> dict[str, Any] | None:
    """The cached result of ``key``, or ``None`` (also for an unreadable file)."""
    path = cache / f"{key}.json"
    try:
        result: dict[str, Any] = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return result if result.get("key") == key else None


def adopt_unpinned_result(cache: Path, cell: Cell) -> dict[str, Any] | None:
    """The result of ``cell`` cached before its SR backend entered the key, if any.

    A learned cell's key names its backend (``extra["sr_backend"]``,
    :mod:`srvo.experiments.sr_backend`); one computed before that has the key of the same cell
    without it and records the backend it ran on. When that backend is the one now chosen it
    is the same computation: the result is stored again under the new key (the old file is
    left as it is) and returned. ``None`` otherwise.
    """
    backend = cell.extra.get("sr_backend")
    if backend is None:
        return None
    unpinned = replace(cell, extra={k: v for k, v in cell.extra.items() if k != "sr_backend"})
    old = load_result(cache, unpinned.key)
    if old is None or old.get("sr_backend") != backend:
        return None
    from srvo.outputs import atomic_write_text

    adopted = {
        **old,
        "key": cell.key,
        "cell": {**old["cell"], "extra": dict(cell.extra)},
        "adopted_from": unpinned.key,
    }
    text = json.dumps(adopted, indent=1)
    atomic_write_text(cache / f"{cell.key}.json", text + "\n")
    stored: dict[str, Any] = json.loads(text)
    return stored


def _log_start(cache: Path, key: str) -> None:
    fd = os.open(cache / EXECUTIONS_LOG, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, f"{key}\n".encode())
    finally:
        os.close(fd)


def _finite(value: Any) -> float | None:
    return float(value) if value is not None and math.isfinite(float(value)) else None


def execute_cell(cell: Cell, cache: str | Path) -> dict[str, Any]:
    """Runs one cell and stores its result in ``cache``; returns the result.

    Never raises for a cell that cannot run (the result says ``"error"``) except on
    ``KeyboardInterrupt`` / ``SystemExit``.
    """
    from srvo.outputs import atomic_write_text
    from srvo.pipeline import run

    cache = Path(cache)
    key = cell.key
    _log_start(cache, key)
    started = time.time()
    result: dict[str, Any] = {
        "key": key,
        "cell": {**asdict(cell), "input_size": list(cell.input_size)},
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(started)),
    }
    try:
        outcome = run(
            cell.source,
            sr=cell.sr,
            size=cell.sr_size or cell.input_size,
            model=cell.model,
            preset=cell.preset,
            degrade=cell.input_size,
            noise=cell.noise,
            camera=cell.camera,
            seed=cell.seed,
            max_frames=cell.max_frames,
            sr_precision=cell.extra.get("sr_precision", "auto"),
            sr_backend=cell.extra.get("sr_backend", "auto"),
            plot=False,
        )
    except Exception as error:  # recorded, never dropped: the cell is part of the table
        result.update(
            {"status": "error", "reason": f"{type(error).__name__}: {error}"},
        )
    else:
        metrics = outcome.metrics or {}
        s = outcome.summary
        failed = bool(metrics.get("failed", True))
        reason = metrics.get("error")
        if failed and reason is None:
            reason = (
                f"completeness {100 * metrics.get('completeness', 0.0):.0f} % < "
                f"{100 * metrics.get('min_completeness', 0.9):.0f} % "
                f"({s['tracked']} tracked, {s['lost']} lost, {s['initializing']} initialising)"
            )
        result.update(
            {
                "status": "failed" if failed else "ok",
                "reason": reason,
                "ate_rmse_m": _finite(metrics.get("ate_rmse_m")),
                "ate_paper_rmse_m": _finite(metrics.get("ate_paper_rmse_m")),
                "completeness": float(metrics.get("completeness", 0.0)),
                "frames": s["frames"],
                "tracked": s["tracked"],
                "lost": s["lost"],
                "keyframes": s["keyframes"],
                "odometry_size": s["odometry_size"],
                "fps": s["fps_end_to_end"],
                "fps_sr": s["fps_sr"],
                "fps_odometry": s["fps_odometry"],
                "sr_ms": s["sr_ms_mean"],
                "vo_ms": s["vo_ms_mean"],
                "wall_secs": s["wall_secs"],
                # What ran (in the key when the grid fixed it, srvo.experiments.sr_backend;
                # a cell left to "auto" picked it at load time).
                "sr_backend": s.get("sr_backend"),
                "sr_precision": s.get("sr_precision"),
            }
        )
    result["seconds"] = time.time() - started
    text = json.dumps(result, indent=1)
    atomic_write_text(cache / f"{key}.json", text + "\n")
    stored: dict[str, Any] = json.loads(text)  # what a cached rerun returns (lists, not tuples)
    return stored
