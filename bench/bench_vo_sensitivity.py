"""How much the odometry's ATE moves under small setting changes (bench/results/vo_sensitivity.md).

Run: ``python bench/bench_vo_sensitivity.py SUITE_ROOT`` after ``make setup``, where
``SUITE_ROOT/ideal`` is the ``ideal`` suite of ``bench/bench_vo.py`` (300 frames; built with
``srvo suite ideal`` when missing). Every input of the chosen size runs once per variant: the
default preset, then the preset with one setting changed a little (``srvo vo --set KEY=VALUE``).

Why: the odometry issue's accuracy target is a median over nine runs. A robust estimator's
error should barely move when its Huber threshold goes from 9 to 12 or its keyframe rate by
20 %; where one run's error moves by 2× under such a change, that run's figure says more
about which points and keyframes happened to be chosen than about the method, and so does a
median that crosses a target under one of them. The report gives, per run, the ATE under every
variant and its spread (largest over smallest), and per variant the median / mean / worst,
so that a change of the engine can be judged against the noise of the figure it moves.

``--variants "preset,robustness off"`` measures instead what the robustness machinery (impulse
filter, loss tests) costs on clean input, in accuracy and frames/s (``--workers 1`` for fps
that no other run shares).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from bench_data import report_header, write_report  # type: ignore[import-not-found]
from bench_vo import inputs  # type: ignore[import-not-found]

# Each variant: a label and the settings it changes (none: the preset itself). These run when
# --variants is not given.
DEFAULT_VARIANTS: list[tuple[str, dict[str, float | int]]] = [
    ("preset", {}),
    ("huber 7", {"huber": 7.0}),
    ("huber 12", {"huber": 12.0}),
    ("huber 15", {"huber": 15.0}),
    ("keyframes ×0.8", {"keyframe_weight": 0.8}),
    ("keyframes ×1.25", {"keyframe_weight": 1.25}),
    ("12 BA iterations", {"ba_iterations": 12}),
]
# Run only when named.
OPTIONAL_VARIANTS: list[tuple[str, dict[str, float | int]]] = [
    ("keyframes ×0.7", {"keyframe_weight": 0.7}),
    # DSO's immature-point deletion off (OdometryConfig::prune_immature, on by default since
    # session 21; bench/results/vo_immature.md, table2_hard.md).
    ("keep immature", {"prune_immature": False}),
    # Points may pass beyond infinity (OdometryConfig::min_idepth; vo_min_idepth.md).
    ("min idepth -0.2", {"min_idepth": -0.2}),
    # DSO's deletion of outlier residuals after each BA (OdometryConfig::drop_outlier_residuals).
    ("drop outlier residuals", {"drop_outlier_residuals": True}),
    # The impulse filter alone off (a pixel above or below all eight neighbours is replaced).
    ("no impulse filter", {"impulse_threshold": 0.0}),
    # Not a small change: the robustness machinery of the engine switched off (no impulse
    # filter; the loss tests can never fire, so neither can recovery). On clean input it
    # should cost neither accuracy nor speed (the robustness issue's "ideal" target).
    (
        "robustness off",
        {"impulse_threshold": 0.0, "lost_rmse_factor": 1e9, "min_inlier_fraction": 0.0},
    ),
]
VARIANTS = DEFAULT_VARIANTS + OPTIONAL_VARIANTS

CHILD = r"""
import json, sys
from srvo.vo import run_odometry
run = run_odometry(sys.argv[1], preset=sys.argv[2], settings=json.loads(sys.argv[3]))
s = run.summary
print(json.dumps({k: s.get(k) for k in ("tracked", "frames", "keyframes", "lost",
                                          "ate_percent_of_length", "ate_sim3_m", "fps")}))
"""


# The scenes of the ideal suite, in its order.
SCENES = ("room", "corridor", "open")


def extra_seed_render(root: Path, scene: str, seed: int, size: str) -> Path:
    """The ``ideal``-style render of ``scene`` with another seed (rendered when missing)."""
    folder = root / "extra_seeds" / f"{scene}_s{seed}_{size}" / "render"
    if not (folder / "groundtruth.txt").exists():
        subprocess.run(
            [
                sys.executable,
                "-m",
                "srvo",
                "synth",
                "--scene",
                scene,
                "--seed",
                str(seed),
                "--frames",
                "300",
                "--size",
                size,
                str(folder),
            ],
            check=True,
            stdout=subprocess.DEVNULL,
        )
    return folder


def run_one(folder: Path, preset: str, settings: dict[str, float | int]) -> dict[str, object]:
    """One run in a child process (a crash or error is reported, not raised)."""
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(folder), preset, json.dumps(settings)],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        return {"error": (proc.stderr.strip().splitlines() or ["?"])[-1]}
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="folder holding the ideal suite (ROOT/ideal)")
    parser.add_argument("--size", default="640x480", help="input size to run (default 640x480)")
    parser.add_argument("--preset", choices=("default", "fast"), default="default")
    parser.add_argument("--workers", type=int, default=2, help="runs at once (default 2)")
    defaults = [label for label, _ in DEFAULT_VARIANTS]
    parser.add_argument(
        "--variants",
        default=",".join(defaults),
        help=f"comma-separated labels of the variants to run (default: {', '.join(defaults)}"
        f"; known: {', '.join(label for label, _ in VARIANTS)})",
    )
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "vo_sensitivity.md"
    )
    parser.add_argument("--note", default=None, help="a line for the report (e.g. the commit)")
    parser.add_argument(
        "--extra-seeds",
        default="",
        help="comma-separated seeds beyond the suite's 1-3 (e.g. 4,5,6): every scene is "
        "rendered with them at --size, 300 frames (srvo synth, ROOT/extra_seeds, built when "
        "missing) and run too, so that a change is judged on more than the nine runs",
    )
    args = parser.parse_args()

    suite = args.root / "ideal"
    if not (suite / "manifest.json").exists():
        subprocess.run(
            [sys.executable, "-m", "srvo", "suite", "ideal", str(suite), "--frames", "300"],
            check=True,
        )
    known = dict(VARIANTS)
    chosen = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in chosen if v not in known]
    if unknown or not chosen:
        parser.error(f"unknown variant(s) {unknown}; known: {', '.join(known)}")
    variants = [(label, known[label]) for label in chosen]
    folders = [f for f in inputs(suite) if f.parent.name.endswith(args.size)]
    if not folders:
        parser.error(f"no {args.size} input in {suite}")
    try:
        extra = [int(v) for v in args.extra_seeds.split(",") if v.strip()]
    except ValueError:
        parser.error(f"--extra-seeds: not a list of integers: {args.extra_seeds!r}")
    folders += [
        extra_seed_render(args.root, scene, seed, args.size) for scene in SCENES for seed in extra
    ]
    jobs = [(f, label, settings) for f in folders for label, settings in variants]
    with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
        results = list(pool.map(lambda j: run_one(j[0], args.preset, j[2]), jobs))
    table: dict[str, dict[str, dict[str, object]]] = {}
    for (folder, label, _), res in zip(jobs, results, strict=True):
        table.setdefault(folder.parent.name, {})[label] = res
        print(folder.parent.name, label, res, flush=True)

    labels = [label for label, _ in variants]
    command = "python bench/bench_vo_sensitivity.py " + " ".join(sys.argv[1:])
    lines = report_header("Odometry accuracy under small setting changes", command)
    if args.note:
        lines.append(f"- {args.note}")
    lines += [
        "",
        f"Preset `{args.preset}`, the `ideal` suite's {args.size} inputs (300 frames)"
        + (f" and its scenes rendered with seeds {args.extra_seeds}" if extra else "")
        + ". ATE: "
        "Sim(3), every frame, % of the ground truth's path length. Variants change one "
        "setting of the preset (`srvo vo --set`): "
        + "; ".join(
            f"**{label}** `{json.dumps(s)}`" if s else f"**{label}** (none)"
            for label, s in variants
        )
        + ". *spread*: a run's largest ATE over its smallest. A run that was not tracked "
        "in full is marked `*`.",
        "",
        "| run | " + " | ".join(labels) + " | spread |",
        "|---|" + "---|" * (len(labels) + 1),
    ]

    def cell(res: dict[str, object]) -> str:
        if "error" in res:
            return "error"
        mark = "" if res["tracked"] == res["frames"] else "*"
        return f"{res['ate_percent_of_length']:.3f}{mark}"

    def ate(res: dict[str, object]) -> float | None:
        v = res.get("ate_percent_of_length")
        return float(v) if isinstance(v, (int, float)) else None

    for run, row in table.items():
        values = [v for v in (ate(row[label]) for label in labels) if v is not None]
        spread = f"{max(values) / min(values):.2f}×" if values and min(values) > 0 else "–"
        lines.append(f"| {run} | " + " | ".join(cell(row[lb]) for lb in labels) + f" | {spread} |")
    lines += ["", "| variant | median | mean | worst | runs tracked in full | mean fps |"]
    lines += ["|---|---|---|---|---|---|"]
    medians = []
    for label in labels:
        col = [table[run][label] for run in table]
        values = [v for v in (ate(r) for r in col) if v is not None]
        full = sum(1 for r in col if "error" not in r and r["tracked"] == r["frames"])
        fps = [float(r["fps"]) for r in col if isinstance(r.get("fps"), (int, float))]
        mean_fps = f"{statistics.mean(fps):.1f}" if fps else "–"
        if values:
            medians.append(statistics.median(values))
            lines.append(
                f"| {label} | {statistics.median(values):.3f} | {statistics.mean(values):.3f} "
                f"| {max(values):.3f} | {full}/{len(col)} | {mean_fps} |"
            )
        else:
            lines.append(f"| {label} | – | – | – | {full}/{len(col)} | {mean_fps} |")
    if medians:
        lines += [
            "",
            f"Median of the {len(table)} runs over the variants: {min(medians):.3f} to "
            f"{max(medians):.3f} % of length.",
        ]
    write_report(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
