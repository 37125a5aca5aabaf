"""The paper's experiments as resumable grids on Dask distributed.

- :mod:`srvo.experiments.resolution`: ATE and time against input resolution (Figs. 2, 3).
- :mod:`srvo.experiments.table2`: ATE and fps per method at the LR sizes (Table 2).
- ``srvo experiment table1`` (SR quality, :mod:`srvo.sr.table1`) joins the same command.

Each cell (sequence × resolution × method × repeat, :class:`~srvo.experiments.cells.Cell`) is
one task, cached by a content hash (:mod:`srvo.experiments.digest`) in ``OUT/cells/``
(:mod:`srvo.experiments.runner`). Dask is imported only when a distributed run starts.
"""

from __future__ import annotations

from srvo.experiments.cells import Cell, execute_cell, load_result
from srvo.experiments.inputs import InputSpec, SuiteEntry, read_sequences
from srvo.experiments.runner import RunStats, executions, open_experiment_folder, run_cells

__all__ = [
    "Cell",
    "InputSpec",
    "RunStats",
    "SuiteEntry",
    "execute_cell",
    "executions",
    "load_result",
    "open_experiment_folder",
    "read_sequences",
    "run_cells",
]
