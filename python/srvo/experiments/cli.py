"""``srvo experiment {table1,resolution,table2}``: the paper's experiments from the command line."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from srvo.cliutil import add_sr_backend_option, int_range, parse_size, positive_int

__all__ = ["add_experiment_subcommand"]


def _widths(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected widths like 320,704, got {text!r}") from None
    if not values or any(v < 16 or v > 4096 or v % 4 for v in values):
        raise argparse.ArgumentTypeError(
            f"widths must be multiples of 4 in [16, 4096], got {text!r}"
        )
    return values


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("suite", type=Path, metavar="SUITE_DIR", help="srvo suite or sequence folders")
    p.add_argument("out", type=Path, metavar="OUT", help="experiment folder (resumed if present)")
    p.add_argument("--repeats", type=int_range(1, 100), default=1)
    p.add_argument("--preset", choices=("default", "fast"), default="default")
    p.add_argument("--max-frames", type=positive_int, default=None)
    d = p.add_argument_group("execution")
    d.add_argument("--scheduler", default=None, metavar="ADDRESS", help="existing Dask cluster")
    d.add_argument("--workers", type=int_range(1, 256), default=2, help="LocalCluster workers")
    d.add_argument("--serial", action="store_true", help="run in this process, without Dask")


def add_experiment_subcommand(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Adds ``srvo experiment`` with ``table1``, ``resolution`` and ``table2``."""
    from srvo.sr.cli import add_table1_subcommand

    p = sub.add_parser("experiment", help="reproduce the reference paper's experiments")
    exp = p.add_subparsers(dest="experiment", required=True)
    add_table1_subcommand(exp)
    r = exp.add_parser(
        "resolution",
        help="ATE and ms/frame against input resolution (Figs. 2, 3) on Dask",
        description="Track every clean sequence of SUITE_DIR at 4:3 sizes; write OUT/"
        "resolution.md, .csv and the heat map and curves. Finished cells are cached in OUT/cells.",
    )
    _common(r)
    r.add_argument(
        "--widths", type=_widths, default=None, help="comma-separated 4:3 widths (160..1280)"
    )
    r.set_defaults(func=_run_resolution)
    t = exp.add_parser(
        "table2",
        help="ATE and fps of LR / bicubic / median / SR at the LR sizes (Table 2) on Dask",
        description="Degrade each sequence as its suite recorded it, super-resolve by each method "
        "and track; write OUT/table2.md and .csv. Finished cells are cached in OUT/cells.",
    )
    _common(t)
    t.add_argument(
        "--methods",
        default=None,
        help="comma-separated rows among LR, bicubic, median+bicubic, paper, fast, rt "
        "(default: all); a learned row may name its SR precision, e.g. paper@bf16",
    )
    t.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="LABEL=FILE.onnx",
        help="an extra SR row (e.g. SRCNN=srcnn.onnx); repeatable",
    )
    t.add_argument(
        "--size", type=parse_size, action="append", default=None, help="LR size(s) to use"
    )
    add_sr_backend_option(
        t,
        "SR backend of the learned rows (auto: measured once per model and LR size, "
        "kept in OUT/sr_backends.json so a resumed run uses the same)",
    )
    t.set_defaults(func=_run_table2)


def _workers(args: argparse.Namespace) -> str:
    if args.serial:
        return "serially in one process"
    if args.scheduler:
        return f"on the Dask cluster at {args.scheduler}"
    return f"on a Dask LocalCluster of {args.workers} single-threaded workers"


def _execute(args: argparse.Namespace, kind: str, cells: list[Any]) -> list[dict[str, Any]]:
    from srvo.experiments.runner import open_experiment_folder, run_cells

    cache = open_experiment_folder(args.out, kind)
    results, stats = run_cells(
        cells,
        cache,
        scheduler=args.scheduler,
        workers=args.workers,
        serial=args.serial,
        echo=print,
    )
    print(stats)
    return results


def _run_resolution(args: argparse.Namespace) -> int:
    from srvo.experiments.inputs import read_sequences
    from srvo.experiments.resolution import DEFAULT_WIDTHS, resolution_cells, write_report

    cells = resolution_cells(
        read_sequences(args.suite),
        args.widths or DEFAULT_WIDTHS,
        repeats=args.repeats,
        preset=args.preset,
        max_frames=args.max_frames,
    )
    results = _execute(args, "resolution", cells)
    print(write_report(results, args.out, workers=_workers(args)))
    return 0


def _run_table2(args: argparse.Namespace) -> int:
    from srvo.experiments.inputs import read_sequences
    from srvo.experiments.runner import open_experiment_folder
    from srvo.experiments.sr_backend import BackendChoices
    from srvo.experiments.table2 import DEFAULT_METHODS, MethodSpec, table2_cells, write_report

    methods = list(DEFAULT_METHODS)
    if args.methods is not None:
        wanted = [m.strip() for m in args.methods.split(",") if m.strip()]
        known = {m.label: m for m in DEFAULT_METHODS}
        unknown = [m for m in wanted if m.partition("@")[0] not in known]
        if unknown:
            raise ValueError(f"unknown --methods {unknown}; expected some of {', '.join(known)}")
        methods = []
        for m in wanted:
            label, at, precision = m.partition("@")
            methods.append(known[label].at(precision) if at else known[label])
    for item in args.model:
        label, sep, file = item.partition("=")
        if not sep or not label:
            raise ValueError(f"--model must be LABEL=FILE.onnx, got {item!r}")
        from srvo.sr.infer import OnnxModel

        OnnxModel(file)  # a missing or corrupt model fails here, before any cell runs
        methods.append(MethodSpec(label, "onnx", Path(file)))
    entries = read_sequences(args.suite)
    open_experiment_folder(args.out, "table2")  # before the backend record is written in it
    cells = table2_cells(
        entries,
        tuple(methods),
        sizes=tuple(args.size) if args.size else None,
        repeats=args.repeats,
        preset=args.preset,
        max_frames=args.max_frames,
        backends=BackendChoices(args.out, args.sr_backend),
    )
    results = _execute(args, "table2", cells)
    print(write_report(results, args.out, workers=_workers(args)))
    return 0
