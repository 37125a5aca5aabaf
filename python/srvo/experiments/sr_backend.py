"""The SR backend of an experiment's learned rows, chosen once and kept with the experiment.

``SuperResolver(backend="auto")`` times the installed backends when a model loads
(:func:`srvo.sr.backends.fastest_session`). Left to each cell, every worker process would
measure for itself, and where two backends are close the cells of one row, or a resumed run
and its first half, would run different backends: different output bytes, so a table that
cannot be reproduced from its own cache. So an experiment decides per (model file, LR size,
precision) before any cell runs:

- a backend named with ``--sr-backend`` is used as it is;
- ``"auto"`` is measured once, in the process that builds the grid, and the choice is stored
  in ``OUT/sr_backends.json`` (with the timings, the CPU and the date). A resumed run reads it
  back instead of measuring again, so it computes the missing cells on the backend the
  finished ones used; delete the file to measure afresh.

The chosen name is part of each learned cell's key (``extra["sr_backend"]``), so a cached
result is reused only for the backend that produced it. A cell cached before the backend
entered the key is reused when the backend it recorded is the one chosen
(:func:`srvo.experiments.cells.adopt_unpinned_result`), computed again otherwise.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

__all__ = ["CHOICES_FILE", "BackendChoices", "choice_key"]

logger = logging.getLogger(__name__)

CHOICES_FILE = "sr_backends.json"
"""Where an experiment folder keeps its ``"auto"`` backend choices."""


def choice_key(model_digest: str, lr_size: tuple[int, int], precision: str) -> str:
    """The record a choice is stored under: the model's bytes, the input size, the precision."""
    return f"{model_digest}:{lr_size[0]}x{lr_size[1]}:{precision}"


class BackendChoices:
    """The backend per learned row of one experiment folder (module docstring).

    Args:
        out: The experiment folder (:func:`srvo.experiments.open_experiment_folder` made it).
        requested: ``"auto"`` or a backend of :data:`srvo.sr.backends.BACKENDS`.

    Raises:
        ValueError: An unknown backend name.
        ImportError: A named backend that is not installed.
    """

    def __init__(self, out: Path, requested: str = "auto") -> None:
        from srvo.sr.backends import resolve_backend

        if requested != "auto":
            resolve_backend(requested)  # fail before any cell: unknown or not installed
        self.requested = requested
        self.path = Path(out) / CHOICES_FILE
        self._records: dict[str, dict[str, Any]] = self._read()
        # Rows that cannot load at a size: asked again for every sequence of the grid, so
        # remembered here rather than loading the model again each time.
        self._unservable: set[str] = set()

    def _read(self) -> dict[str, dict[str, Any]]:
        if not self.path.is_file():
            return {}
        try:
            data = json.loads(self.path.read_text())
            records = data["choices"]
            if not isinstance(records, dict) or not all(
                isinstance(r, dict) and isinstance(r.get("backend"), str) for r in records.values()
            ):
                raise ValueError("choices must map keys to records with a backend")
        except (OSError, ValueError, KeyError, TypeError) as error:
            # Never guess over a damaged record: the user decides (the file is srvo's own).
            raise ValueError(
                f"{self.path} is not a readable backend record ({error}); "
                "delete it to choose the backends afresh"
            ) from error
        return dict(records)

    def backend_for(
        self,
        sr: str,
        *,
        model: Path | None,
        model_digest: str | None,
        lr_size: tuple[int, int],
        hr_size: tuple[int, int],
        precision: str,
    ) -> str | None:
        """The backend the cells of this row and size run on.

        ``None`` when there is nothing to choose for: a row whose model cannot be found or does
        not serve the size (its cells record that error themselves).
        """
        if self.requested != "auto":
            return self.requested
        if model_digest is None:
            return None
        key = choice_key(model_digest, lr_size, precision)
        if key in self._records:
            return str(self._records[key]["backend"])
        if key in self._unservable:
            return None
        from srvo.machine import cpu_model
        from srvo.sr import SuperResolver

        try:
            # The cells' own settings: one SR thread, the row's precision.
            loaded = SuperResolver(
                sr, size=hr_size, model=model, threads=1, backend="auto", precision=precision
            ).model_for(lr_size)
        except (ValueError, FileNotFoundError) as error:
            logger.info("no backend chosen for %s at %s: %s", sr, lr_size, error)
            loaded = None
        if loaded is None:
            self._unservable.add(key)
            return None
        self._records[key] = {
            "backend": loaded.backend,
            "seconds_per_run": loaded.timings,
            "cpu": cpu_model(),
            "chosen": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        self._write()
        return loaded.backend

    def _write(self) -> None:
        from srvo.outputs import atomic_write_text

        text = json.dumps({"choices": self._records}, indent=1, sort_keys=True)
        atomic_write_text(self.path, text + "\n")
