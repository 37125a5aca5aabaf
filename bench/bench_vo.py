"""Odometry benchmark: ``srvo vo`` on the ``ideal`` and ``paper`` suites, to bench/results/vo.md.

Run: ``python bench/bench_vo.py SUITE_ROOT`` after ``make setup``. ``SUITE_ROOT`` is built
(``srvo suite ideal|paper``) when missing; ``--frames N`` shortens every sequence (the issue's
targets are for 300). Per run: frames tracked, keyframes, Sim(3) ATE (mm and % of the path
length), RPE (1 frame, after the Sim(3) alignment: a monocular scale is arbitrary), fps (wall
clock, tracking and mapping) and the peak RSS of the run, measured in a child process so that
runs do not share memory.

``--suite hard`` (alone, or with ``--pan``) writes ``bench/results/vo_hard.md`` instead: every
input of the ``hard`` suite (150-frame cut unless ``--frames``) run twice, with the folder's
true ``pcalib.txt`` / ``vignette.png`` applied and without them (``srvo vo --no-photometric``;
with ``--online-vignette`` those runs estimate the vignetting online, as ``srvo vo
--no-photometric --online-vignette``),
reporting frames tracked, lost, segments, the ATE of the longest segment and over all frames
(every segment Sim(3)-aligned on its own), completeness and fps, then a pass/fail line per
target of the robustness issue. ``--scene``, ``--seed``, ``--size`` and ``--preset-filter``
build and run a subset (the manifest records it; every input keeps its full-suite seed).
``--pan`` adds renders whose camera turns at up to 6° per frame (:class:`PanPath`), recorded
through the ``mild`` camera preset (its motion blur, rolling shutter and the rest) at
640x480, 320x240 and 192x144.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from bench_data import report_header  # type: ignore[import-not-found]
from srvo.vo import parse_setting

CHILD = r"""
import json, resource, sys
import numpy as np
from srvo.data import Sequence
from srvo.eval import rpe
from srvo.vo import run_odometry
run = run_odometry(
    sys.argv[1],
    preset=sys.argv[2],
    photometric=sys.argv[3] == "1",
    online_vignette=sys.argv[4] == "1",
    settings=json.loads(sys.argv[5]),
)
s = dict(run.summary)
t = run.trajectory
s["finite_poses"] = bool(np.isfinite(t.positions).all() and np.isfinite(t.quaternions_xyzw).all())
gt = Sequence(sys.argv[1]).groundtruth
if gt is not None and len(run.trajectory) > 2:
    try:
        s["rpe_trans_m"] = float(
            rpe(gt, run.trajectory, delta_frames=1, align_method="sim3").trans.rmse
        )
    except Exception as error:  # reported, not hidden
        s["rpe_error"] = str(error)
s["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(s))
"""


# Engine settings over the preset for every run (``--set KEY=VALUE``, as ``srvo vo --set``).
SETTINGS: dict[str, float | int | bool] = {}


def run_one(
    folder: Path, preset: str, *, photometric: bool = True, online_vignette: bool = False
) -> dict[str, object]:
    flags = ["1" if photometric else "0", "1" if online_vignette else "0", json.dumps(SETTINGS)]
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(folder), preset, *flags],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        return {
            "sequence": str(folder),
            "returncode": proc.returncode,
            "error": proc.stderr.strip().splitlines()[-1:],
        }
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def inputs(root: Path) -> list[Path]:
    """The input folders of a suite: its recorded inputs, or the clean renders (``ideal``)."""
    manifest = json.loads((root / "manifest.json").read_text())
    out: list[Path] = []
    for seq in manifest["sequences"]:
        recorded = seq.get("inputs") or []
        if recorded:
            out += [root / inp["path"] for inp in recorded]
        else:
            out.append(root / seq["groundtruth"])
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="folder holding the suites (built when missing)")
    parser.add_argument(
        "--suite", choices=("ideal", "paper", "hard"), action="append", default=None
    )
    parser.add_argument("--frames", type=int, default=None, help="override sequence length")
    parser.add_argument("--preset", choices=("default", "fast"), default="default")
    parser.add_argument(
        "--set",
        dest="settings",
        type=parse_setting,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one engine setting of the preset in every run (repeatable; srvo vo --set)",
    )
    parser.add_argument("--out", type=Path, default=None, help="results file")
    hard = parser.add_argument_group("hard suite and pan test (to vo_hard.md)")
    hard.add_argument("--scene", action="append", default=None, help="only this scene")
    hard.add_argument("--seed", type=int, action="append", default=None, help="only this seed")
    hard.add_argument("--size", action="append", default=None, help="only this WxH input")
    hard.add_argument(
        "--preset-filter", action="append", default=None, help="only this camera preset"
    )
    hard.add_argument("--pan", action="store_true", help="add the pan test")
    hard.add_argument(
        "--online-vignette",
        action="store_true",
        help="no-calib runs estimate the vignetting online (srvo vo --online-vignette)",
    )
    hard.add_argument(
        "--supersample",
        type=int,
        default=1,
        help="build the hard suite's renders supersampled N x N (srvo suite --supersample; "
        "default 1, the suite's definition)",
    )
    hard.add_argument("--pan-frames", type=int, default=150)
    hard.add_argument("--pan-size", action="append", default=None, help="pan input WxH")
    hard.add_argument(
        "--note", default="", help="a line for the results file (e.g. the load of the machine)"
    )
    hard.add_argument(
        "--report-only",
        type=Path,
        default=None,
        metavar="LOG",
        help="no runs: rewrite the results file from the JSON lines an earlier run printed",
    )
    args = parser.parse_args()
    SETTINGS.update(dict(args.settings))
    if (args.suite and "hard" in args.suite) or args.pan:
        if args.suite and set(args.suite) - {"hard"}:
            parser.error("--suite hard / --pan cannot be mixed with ideal or paper")
        return hard_main(args)
    args.out = args.out or Path("bench/results/vo.md")
    suites = args.suite or ["ideal", "paper"]
    rows: list[dict[str, object]] = []
    for suite in suites:
        root = args.root / suite
        if not (root / "manifest.json").exists():
            cmd = ["srvo", "suite", suite, str(root)]
            if args.frames:
                cmd += ["--frames", str(args.frames)]
            subprocess.run(cmd, check=True)
        for folder in inputs(root):
            r = run_one(folder, args.preset)
            r["suite"] = suite
            rows.append(r)
            print(json.dumps(r), flush=True)
    cmd = f"python bench/bench_vo.py {args.root} " + " ".join(
        [f"--suite {s}" for s in suites]
        + ([f"--frames {args.frames}"] if args.frames else [])
        + [f"--preset {args.preset}"]
        + [f"--set {k}={json.dumps(v)}" for k, v in SETTINGS.items()]
    )
    lines = report_header("Odometry benchmark (srvo vo)", cmd)
    lines += [
        "",
        "| suite | input | frames | tracked | lost | keyframes | ATE mm | ATE % length | "
        "RPE mm | fps | peak RSS MB |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def f(v: object, scale: float = 1.0, digits: int = 2) -> str:
        return f"{float(v) * scale:.{digits}f}" if isinstance(v, (int, float)) else "—"

    for r in rows:
        name = Path(str(r.get("sequence", "?")))
        label = f"{name.parent.name}/{name.name}"
        if "error" in r:
            lines.append(f"| {r['suite']} | {label} | error: {r['error']} |||||||||")
            continue
        lines.append(
            f"| {r['suite']} | {label} | {r['frames']} | {r['tracked']} | {r['lost']} | "
            f"{r['keyframes']} | {f(r.get('ate_sim3_m'), 1000, 1)} | "
            f"{f(r.get('ate_percent_of_length'), 1, 3)} | {f(r.get('rpe_trans_m'), 1000, 2)} | "
            f"{f(r.get('fps'), 1, 1)} | {f(r.get('peak_rss_mb'), 1, 0)} |"
        )
    lines.append("")
    lines.append(
        f"Peak RSS of this driver: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f}"
        " MB. fps counts the engine's tracking and mapping and the frame reading, wall clock."
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(args.out)
    print(f"wrote {args.out}")
    return 0


HARD_FRAMES = 150
"""The ``hard`` suite's cut (the issue's targets are for 150 frames)."""

PAN_SIZES = ("640x480", "320x240", "192x144")
PAN_PEAK_DEG_PER_FRAME = 6.0
PAN_FPS = 30.0


def _size(text: str) -> tuple[int, int]:
    w, h = text.lower().split("x")
    return int(w), int(h)


def build_hard(args: argparse.Namespace) -> Path:
    """The ``hard`` suite (or the subset the filters ask for) under ``root/hard``."""
    from srvo.data.suites import build_suite

    root = args.root / "hard"
    if (root / "manifest.json").exists():
        return root
    sizes = {_size(t) for t in args.size} if args.size else None
    filters = [
        f"scene {'/'.join(args.scene)}" if args.scene else "",
        f"seed {'/'.join(map(str, args.seed))}" if args.seed else "",
        f"size {'/'.join(args.size)}" if args.size else "",
        f"preset {'/'.join(args.preset_filter)}" if args.preset_filter else "",
    ]
    subset = ", ".join(f for f in filters if f) or None
    build_suite(
        "hard",
        root,
        frames=args.frames or HARD_FRAMES,
        supersample=args.supersample,
        sequences=lambda q: (
            (not args.scene or q.scene in args.scene) and (not args.seed or q.seed in args.seed)
        ),
        inputs=lambda i: (
            (sizes is None or (i.width, i.height) in sizes)
            and (not args.preset_filter or i.preset in args.preset_filter)
        ),
        subset=subset or "the whole suite",
    )
    return root


def build_pan(args: argparse.Namespace) -> list[tuple[Path, dict[str, object]]]:
    """Pan renders (room, seed 1, 640x480) recorded through ``mild`` at each pan size."""
    import math

    from srvo.data.camera_path import PanPath, path_for_scene
    from srvo.data.degrade import DegradeConfig, degrade_sequence
    from srvo.data.scene import build_scene
    from srvo.data.synth import SynthConfig, synthesize

    root = args.root / "pan"
    render = root / "render"
    if not render.exists():
        base = path_for_scene(build_scene("room", 1), 1)
        peak = math.radians(PAN_PEAK_DEG_PER_FRAME) * PAN_FPS
        synthesize(
            render,
            SynthConfig(frames=args.pan_frames, width=640, height=480, scene="room", seed=1),
            camera_path=PanPath(base, peak_rate_rad_per_s=peak, period_secs=4.0, start_secs=1.0),
        )
    out = []
    for k, text in enumerate(args.pan_size or PAN_SIZES):
        w, h = _size(text)
        folder = root / f"{w}x{h}_mild"
        if not folder.exists():
            degrade_sequence(render, folder, DegradeConfig(w, h, seed=7000 + k, camera="mild"))
        out.append((folder, {"suite": "pan", "width": w, "height": h, "preset": "mild"}))
    return out


def hard_inputs(root: Path) -> list[tuple[Path, dict[str, object]]]:
    manifest = json.loads((root / "manifest.json").read_text())
    return [
        (root / i["path"], {"suite": "hard", **{k: i[k] for k in ("width", "height", "preset")}})
        for q in manifest["sequences"]
        for i in q["inputs"]
    ]


def _num(r: dict[str, object], key: str) -> float:
    v = r.get(key)
    return float(v) if isinstance(v, (int, float)) else float("nan")


def _tracked_fraction(r: dict[str, object]) -> float:
    return _num(r, "tracked") / _num(r, "frames")


def _crashed(r: dict[str, object]) -> bool:
    return "error" in r or not r.get("finite_poses", False)


def target_lines(rows: list[dict[str, object]]) -> list[str]:
    """One ``PASS`` / ``FAIL`` / ``not measured`` line per target of the issue."""

    def judge(
        name: str, runs: list[dict[str, object]], ok: Callable[[dict[str, object]], bool]
    ) -> str:
        if not runs:
            return f"- not measured: {name} (no such run in this table)"
        bad = [r for r in runs if not ok(r)]
        verdict = "PASS" if not bad else "FAIL"
        failing = "; failing: " + ", ".join(_label(r) for r in bad) if bad else ""
        return f"- **{verdict}** {name}: {len(runs) - len(bad)}/{len(runs)} runs{failing}"

    hard = [r for r in rows if r["suite"] == "hard"]
    pan = [r for r in rows if r["suite"] == "pan"]

    def where(preset: str, calib: bool, sizes: tuple[int, ...]) -> list[dict[str, object]]:
        return [
            r
            for r in hard
            if r["preset"] == preset and r["calibrated"] == calib and r["width"] in sizes
        ]

    def full_one_segment(r: dict[str, object]) -> bool:
        return not _crashed(r) and r["tracked"] == r["frames"] and r.get("segments") == 1

    lines = [
        judge("no NaN pose, panic or non-zero exit (every run)", rows, lambda r: not _crashed(r)),
        judge(
            "`vignette` without calibration, 704x528 and 320x240: every frame tracked, one "
            "segment, ATE <= 0.1 % of length",
            where("vignette", False, (704, 320)),
            lambda r: full_one_segment(r) and _num(r, "ate_percent_of_length") <= 0.1,
        ),
        judge(
            "`vignette` without calibration, 192x144: every frame tracked, one segment, "
            "ATE <= 0.3 % of length",
            where("vignette", False, (192,)),
            lambda r: full_one_segment(r) and _num(r, "ate_percent_of_length") <= 0.3,
        ),
        judge(
            "`mild` with the true calibration, 704x528 and 320x240: >= 95 % of frames tracked, "
            "ATE of the longest segment <= 0.5 % of length",
            where("mild", True, (704, 320)),
            lambda r: (
                not _crashed(r)
                and _tracked_fraction(r) >= 0.95
                and _num(r, "ate_longest_segment_percent") <= 0.5
            ),
        ),
        judge(
            "`mild` without calibration, 704x528 and 320x240: >= 90 % of frames tracked",
            where("mild", False, (704, 320)),
            lambda r: not _crashed(r) and _tracked_fraction(r) >= 0.90,
        ),
        judge(
            "pan (up to 6 deg/frame, `mild`, true calibration): every frame tracked, one segment",
            [r for r in pan if r["calibrated"]],
            full_one_segment,
        ),
        judge(
            "pan without calibration (not a target of the issue, for reference): every frame "
            "tracked, one segment",
            [r for r in pan if not r["calibrated"]],
            full_one_segment,
        ),
        "- not measured here: the `ideal` table within 5 % of vo.md's ATE and 10 % of its fps "
        "with the robustness machinery on against off (`bench/bench_vo_sensitivity.py ROOT "
        '--variants "preset,robustness off" --workers 1`, to bench/results/'
        "vo_robustness_cost.md)",
    ]
    return lines


def _label(r: dict[str, object]) -> str:
    name = Path(str(r.get("sequence", "?")))
    calib = "calib" if r.get("calibrated") else "no calib"
    return f"{name.parent.name}/{name.name} ({calib})"


def hard_main(args: argparse.Namespace) -> int:
    import subprocess as sp

    out = args.out or Path("bench/results/vo_hard.md")
    todo: list[tuple[Path, dict[str, object]]] = []
    rows: list[dict[str, object]] = []
    supersample = 1
    if args.report_only is not None:
        lines = args.report_only.read_text().splitlines()
        rows = [json.loads(line) for line in lines if line.startswith("{")]
    elif args.suite:
        hard_root = build_hard(args)
        manifest = json.loads((hard_root / "manifest.json").read_text())
        supersample = int(manifest.get("supersample", 1))
        todo += hard_inputs(hard_root)
    if args.pan and args.report_only is None:
        todo += build_pan(args)
    for folder, meta in todo:
        for calibrated in (True, False):
            r = {
                **run_one(
                    folder,
                    args.preset,
                    photometric=calibrated,
                    online_vignette=args.online_vignette,
                ),
                **meta,
            }
            r["calibrated"] = calibrated
            rows.append(r)
            print(json.dumps(r), flush=True)
    argv = list(sys.argv[1:])
    if "--note" in argv:  # the note is a line of its own, not part of the command
        at = argv.index("--note")
        argv[at : at + 2] = ["--note", "NOTE"]
    cmd = "python bench/bench_vo.py " + " ".join(argv)
    commit = sp.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    lines = report_header("Odometry on the hard suite and the pan test (srvo vo)", cmd)
    if args.report_only is not None:
        lines += [f"- report rewritten at commit `{commit}` from the runs in `{args.report_only}`"]
    else:
        lines += [f"- code at commit `{commit}` (plus the working tree's changes, if any)"]
    if args.note:
        lines += [f"- {args.note}"]
    if supersample != 1:
        lines += [
            f"- the hard suite's renders are supersampled {supersample}×{supersample} "
            "(`srvo suite hard --supersample`): each pixel integrates over its area, so the "
            "renderer's texture aliasing is gone; the suite's definition samples once"
        ]
    lines += [
        "",
        "Each input runs twice: **calib** applies the folder's true `pcalib.txt` / "
        "`vignette.png`, **no calib** feeds the raw frames (`srvo vo --no-photometric`"
        + (
            "; here with `--online-vignette`: the vignetting is estimated from the tracked "
            "points and divided out once converged"
            if args.online_vignette
            else ""
        )
        + "; the exposures of `times.txt` are used either way). ATE: every trajectory segment "
        "Sim(3)-aligned on its own; *all* pools the errors of every segment, % of the ground "
        "truth's path length; *longest* is the longest segment, % of the path it covers. "
        "Completeness: estimated frames over all frames. *init*: frames never given a pose "
        "because the map was (re)initialising. fps: wall clock, engine and frame reading.",
        "",
        "| suite | input | calib | frames | tracked | init | lost | segments | ATE longest mm | "
        "longest % | ATE all mm | all % | complete % | fps |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def f(v: object, scale: float = 1.0, digits: int = 2) -> str:
        return f"{float(v) * scale:.{digits}f}" if isinstance(v, (int, float)) else "—"

    for r in rows:
        name = Path(str(r.get("sequence", "?")))
        label = f"{name.parent.name}/{name.name}"
        calib = "calib" if r["calibrated"] else "no calib"
        if "error" in r:
            lines.append(
                f"| {r['suite']} | {label} | {calib} | exit {r.get('returncode')}: "
                f"{r['error']} |||||||||||"
            )
            continue
        nan = "" if r.get("finite_poses") else " **non-finite pose**"
        lines.append(
            f"| {r['suite']} | {label} | {calib} | {r['frames']} | {r['tracked']}{nan} | "
            f"{r['initializing']} | {r['lost']} | {r['segments']} | "
            f"{f(r.get('ate_longest_segment_m'), 1000, 1)} | "
            f"{f(r.get('ate_longest_segment_percent'), 1, 3)} | "
            f"{f(r.get('ate_sim3_m'), 1000, 1)} | {f(r.get('ate_percent_of_length'), 1, 3)} | "
            f"{f(r.get('completeness'), 100, 1)} | {f(r.get('fps'), 1, 1)} |"
        )
    lines += ["", "## Targets (on the runs in this table)", "", *target_lines(rows)]
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
