"""Runs a grid of cells on Dask distributed (or serially), resuming from the cache.

The experiment folder ``OUT`` holds ``cells/`` (one JSON result per finished cell, keyed by
content hash, and ``executions.log``) and the reports. It is srvo's (marker file), grows across
runs and is never replaced: an interrupted experiment resumes where it stopped, and a rerun with
the same inputs computes nothing.

Distributed: a :class:`~distributed.LocalCluster` of ``workers`` single-threaded worker
processes by default, or the cluster at ``scheduler`` (its workers must import srvo and see
``OUT`` and the suite at the same paths). Each uncached cell is one task, submitted with
``pure=False`` under its key; a worker that dies mid-task is replaced by its nanny and the
scheduler reruns the task (up to ``distributed.scheduler.allowed-failures`` times).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from srvo.errors import UnsafeOutputError
from srvo.experiments.cells import (
    EXECUTIONS_LOG,
    Cell,
    adopt_unpinned_result,
    execute_cell,
    load_result,
)
from srvo.outputs import MARKER, mark_output

__all__ = ["DEFAULT_WORKERS", "RunStats", "open_experiment_folder", "run_cells"]

logger = logging.getLogger(__name__)

DEFAULT_WORKERS = 2
"""LocalCluster workers (this project's machines have two cores)."""


class RunStats:
    """How many cells a run took from the cache and how many it computed."""

    def __init__(self, cached: int, computed: int) -> None:
        self.cached = cached
        self.computed = computed

    def __str__(self) -> str:
        return f"{self.computed} cell(s) computed, {self.cached} from the cache"


def open_experiment_folder(out: str | Path, kind: str) -> Path:
    """Creates (or reopens, to resume) the experiment folder; returns its ``cells/`` folder.

    Raises:
        UnsafeOutputError: ``out`` is a file, or a non-empty folder srvo did not write, or an
            srvo folder of another kind.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UnsafeOutputError(f"output {out} exists and is not a folder")
    marker = out / MARKER
    if out.is_dir() and any(out.iterdir()):
        if not marker.is_file():
            raise UnsafeOutputError(
                f"{out} exists but was not written by srvo (no {MARKER} file in it); "
                "choose another folder"
            )
        try:
            written = json.loads(marker.read_text()).get("kind")
        except ValueError:
            written = None
        if written != f"experiment-{kind}":
            raise UnsafeOutputError(
                f"{out} holds srvo output of another kind ({written}); choose another folder"
            )
    cells = out / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    if not marker.is_file():
        mark_output(out, f"experiment-{kind}")
    return cells


def executions(cache: Path) -> list[str]:
    """Keys of every cell execution started in ``cache``, in order."""
    log = cache / EXECUTIONS_LOG
    return log.read_text().split() if log.is_file() else []


def run_cells(
    cells: Sequence[Cell],
    cache: Path,
    *,
    scheduler: str | None = None,
    workers: int = DEFAULT_WORKERS,
    serial: bool = False,
    client: Any = None,
    echo: Callable[[str], None] | None = None,
) -> tuple[list[dict[str, Any]], RunStats]:
    """Results of every cell, in the order of ``cells``, computing only the uncached ones.

    Args:
        cells: The grid.
        cache: The ``cells/`` folder.
        scheduler: Address of an existing Dask scheduler (default: a LocalCluster).
        workers: LocalCluster worker processes.
        serial: Run in this process, no Dask (the reference the distributed run must equal).
        client: An existing :class:`distributed.Client` (tests).
        echo: Progress lines.

    Raises:
        ImportError: Distributed runs without ``dask[distributed]`` (the ``experiments`` extra).
    """
    say = echo or (lambda line: logger.info("%s", line))
    unique: dict[str, Cell] = {}
    for cell in cells:
        unique.setdefault(cell.key, cell)
    results: dict[str, dict[str, Any]] = {}
    for key, cell in unique.items():
        cached = load_result(cache, key) or adopt_unpinned_result(cache, cell)
        if cached is not None:
            results[key] = cached
    todo = [cell for key, cell in unique.items() if key not in results]
    stats = RunStats(len(results), len(todo))
    say(f"{len(unique)} cells: {len(results)} cached, {len(todo)} to compute")
    if todo and serial:
        for k, cell in enumerate(todo):
            results[cell.key] = execute_cell(cell, cache)
            say(f"  [{k + 1}/{len(todo)}] {cell.describe()}: {results[cell.key]['status']}")
    elif todo:
        _run_distributed(todo, cache, results, scheduler, workers, client, say)
    return [results[cell.key] for cell in cells], stats


def _run_distributed(
    todo: list[Cell],
    cache: Path,
    results: dict[str, dict[str, Any]],
    scheduler: str | None,
    workers: int,
    client: Any,
    say: Callable[[str], None],
) -> None:
    try:
        import distributed
    except ImportError:
        raise ImportError(
            "distributed experiments need dask[distributed]: pip install 'srvo[experiments]' "
            "(or use --serial)"
        ) from None
    dask: Any = distributed  # partly typed: its constructors are untyped
    cluster = None
    own_client = client is None
    if own_client:
        if scheduler is None:
            cluster = dask.LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                silence_logs=logging.ERROR,
            )
            client = dask.Client(cluster)
        else:
            client = dask.Client(scheduler)
    try:
        futures = [
            client.submit(execute_cell, cell, str(cache), key=f"cell-{cell.key}", pure=False)
            for cell in todo
        ]
        by_key = {f"cell-{cell.key}": cell for cell in todo}
        for k, future in enumerate(dask.as_completed(futures)):
            result = future.result()
            results[result["key"]] = result
            say(f"  [{k + 1}/{len(todo)}] {by_key[future.key].describe()}: {result['status']}")
    finally:
        if own_client:
            client.close()
            if cluster is not None:
                cluster.close()
