"""A peer odometry against srvo on the same frames, to bench/results/vo_peer.md.

Run: ``python bench/bench_vo_peer.py PEER_DIR SUITE_ROOT [SUITE_ROOT ...]`` after ``make
setup``. Each ``SUITE_ROOT`` is a built suite (``srvo suite ideal|paper``, its
``manifest.json``). ``PEER_DIR`` holds one folder per input with the peer's TUM trajectory in
it (``result.txt``, DSO's name for it; ``--peer-file``). The folders are named by
:func:`input_name`: ``room_s1_640x480`` for an ``ideal`` render, ``room_s1_320x240`` for the
``paper`` suite's 320x240 recording of ``room_s1_704x528``. A peer built by hand (DSO: see
``bench/results/vo_dso_peer.md``) is run outside this repository; this script only reads its
output.

srvo runs every input (``srvo vo --keyframes-out``, the preset of ``--preset``), and both are
scored with ``srvo.eval``'s Sim(3) ATE in % of the ground truth's path length:

- **keyframes against keyframes**, the comparison that needs no assumption about how the peer
  places the frames between its keyframes;
- srvo's every frame, as ``vo.md`` reports it;
- srvo's keyframes cut to the peer's time range. A peer that leaves out its last frames is
  scored over less of the path, where the estimates have had the most refinement: DSO's
  ``result.txt`` omits the keyframes still in its window at the end (``printResult`` skips a
  frame whose ``marginalizedAt`` is its own id, which holds for a keyframe not yet
  marginalised), so its file ends 0.4–0.8 s early on our 10 s renders. The report gives each
  file's end beside the sequence's, and this score shows how much of a gap the cut makes.

Per size: medians, the geometric mean of srvo / peer (keyframes) and the runs the peer wins.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench_data import report_header, write_report  # type: ignore[import-not-found]
from bench_vo import inputs  # type: ignore[import-not-found]
from srvo.eval.metrics import ate
from srvo.eval.trajectory import Trajectory, path_length, read_tum


def input_name(folder: Path) -> str:
    """``room_s1_640x480`` for ``…/room_s1_640x480/render``; ``room_s1_320x240`` for
    ``…/room_s1_704x528/320x240_paper``."""
    if folder.name == "render":
        return folder.parent.name
    scene_seed = folder.parent.name.rsplit("_", 1)[0]
    return f"{scene_seed}_{folder.name.split('_', 1)[0]}"


def until(trajectory: Trajectory, t_max: float) -> Trajectory:
    """The poses of ``trajectory`` up to ``t_max`` seconds."""
    return trajectory.select(np.flatnonzero(trajectory.timestamps_secs <= t_max + 1e-6))


@dataclasses.dataclass(frozen=True)
class Scored:
    """One input's scores (ATE in % of the ground truth's path), or why it has none."""

    input: str
    error: str = ""
    sequence_end: float = 0.0
    peer_end: float = 0.0
    peer_kf: float = 0.0
    srvo_kf: float = 0.0
    srvo_all: float = 0.0
    srvo_kf_peer_range: float = 0.0


def score(folder: Path, peer: Path, preset: str) -> Scored:
    """One input: srvo run now, the peer's file read, both scored on the ground truth."""
    gt = read_tum(folder / "groundtruth.txt")
    path_m = path_length(gt.positions)

    def pct(est: Trajectory) -> float:
        return 100.0 * ate(gt, est).rmse / path_m

    with tempfile.TemporaryDirectory() as tmp:
        traj, kf = Path(tmp) / "traj.txt", Path(tmp) / "kf.txt"
        cmd = [sys.executable, "-m", "srvo", "vo", str(folder), "--preset", preset]
        cmd += ["--out", str(traj), "--keyframes-out", str(kf)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            return Scored(input_name(folder), error=proc.stderr.strip()[-300:])
        srvo_all, srvo_kf = read_tum(traj), read_tum(kf)
    theirs = read_tum(peer)
    peer_end = float(theirs.timestamps_secs.max())
    return Scored(
        input=input_name(folder),
        sequence_end=float(gt.timestamps_secs.max()),
        peer_end=peer_end,
        peer_kf=pct(theirs),
        srvo_kf=pct(srvo_kf),
        srvo_all=pct(srvo_all),
        srvo_kf_peer_range=pct(until(srvo_kf, peer_end)),
    )


def _size(name: str) -> str:
    return name.rsplit("_", 1)[1]


def _geomean(values: np.ndarray) -> float:
    return float(np.exp(np.mean(np.log(values))))


def report(rows: list[Scored], peer_name: str) -> list[str]:
    """The results file's tables: every input, then a summary per input size."""
    ok = [r for r in rows if not r.error]
    lines = [
        "",
        f"ATE in % of the path (Sim(3)); *kf*: keyframes only. *end*: where {peer_name}'s file",
        "ends (seconds; the sequence's end in brackets).",
        "",
        f"| input | {peer_name} kf | end | srvo kf | srvo all frames "
        f"| srvo kf, {peer_name}'s range | srvo / {peer_name}, kf |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in ok:
        lines.append(
            f"| {r.input} | {r.peer_kf:.4f} | {r.peer_end:.2f} ({r.sequence_end:.2f}) "
            f"| {r.srvo_kf:.4f} | {r.srvo_all:.4f} | {r.srvo_kf_peer_range:.4f} "
            f"| {r.srvo_kf / r.peer_kf:.2f} |"
        )
    lines += [f"| {r.input} | – | – | *failed*: {r.error} | – | – | – |" for r in rows if r.error]
    lines += [
        "",
        f"| size | runs | {peer_name} median | srvo kf median | srvo all median "
        f"| srvo / {peer_name} (kf, geometric mean) | same, {peer_name}'s range "
        f"| {peer_name} better |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for size in dict.fromkeys(_size(r.input) for r in ok):
        group = [r for r in ok if _size(r.input) == size]
        peer_kf = np.array([r.peer_kf for r in group])
        srvo_kf = np.array([r.srvo_kf for r in group])
        cut = np.array([r.srvo_kf_peer_range for r in group])
        srvo_all = np.array([r.srvo_all for r in group])
        lines.append(
            f"| {size} | {len(group)} | {np.median(peer_kf):.4f} | {np.median(srvo_kf):.4f} "
            f"| {np.median(srvo_all):.4f} | {_geomean(srvo_kf / peer_kf):.2f} "
            f"| {_geomean(cut / peer_kf):.2f} | {int((peer_kf < srvo_kf).sum())} of {len(group)} |"
        )
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("peer", type=Path, help="one folder per input with the peer's trajectory")
    parser.add_argument("roots", type=Path, nargs="+", help="built suites (manifest.json)")
    parser.add_argument("--peer-name", default="DSO")
    parser.add_argument("--peer-file", default="result.txt")
    parser.add_argument("--preset", choices=("default", "fast"), default="default")
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "vo_peer.md"
    )
    parser.add_argument("--note", default="", help="a line for the report (how the peer ran)")
    args = parser.parse_args()
    rows: list[Scored] = []
    for root in args.roots:
        for folder in inputs(root):
            peer = args.peer / input_name(folder) / args.peer_file
            if not peer.is_file():
                print(f"skipped {input_name(folder)}: no {peer}", file=sys.stderr)
                continue
            rows.append(score(folder, peer, args.preset))
            print(json.dumps(dataclasses.asdict(rows[-1])), flush=True)
    if not rows:
        print(f"error: no input has a trajectory under {args.peer}", file=sys.stderr)
        return 1
    command = "python bench/bench_vo_peer.py " + " ".join(sys.argv[1:])
    lines = report_header(f"srvo against {args.peer_name} on the same frames", command)
    if args.note:
        lines.append(f"- {args.note}")
    write_report(args.out, lines + report(rows, args.peer_name))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
