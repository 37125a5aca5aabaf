"""The online response estimate on the ``hard`` suite, to bench/results/vo_response.md.

Run: ``python bench/bench_response.py HARD_ROOT`` (a built ``hard`` suite, e.g. by
``bench/bench_vo.py ROOT --suite hard``). Every ``mild`` and ``vignette`` input at the chosen
sizes runs as ``srvo vo --no-photometric --online-vignette`` three times, in child processes
on the same engine binary: without the response estimate (``online_response=False``: the
online vignette alone), with it but never a third pass (``response_restart_tolerance=inf``:
the first ``γ̂`` applied, the refined one only reported, which is the code before the
refinement) and as shipped; and once with the folder's true ``pcalib.txt`` / ``vignette.png``
for reference. Per run: the first and the final ``γ̂`` (with standard errors), the passes,
where the estimate and its refit converged, the vignette's corner factor, the ATE over all
frames (every segment Sim(3)-aligned on its own) and the wall time. A child run that fails
reads ``failed`` in its cells and is listed under the table; the outputs are written
atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from bench_data import report_header  # type: ignore[import-not-found]
from srvo.outputs import atomic_write_json, atomic_write_text

CHILD = r"""
import json, math, sys
from srvo.vo import run_odometry
mode = sys.argv[2]
run = run_odometry(
    sys.argv[1],
    photometric=mode == "calibrated",
    online_vignette=mode != "calibrated",
    online_response=mode in ("first", "after"),
    response_restart_tolerance=math.inf if mode == "first" else None,
)
print(json.dumps(run.summary))
"""

MODES = ("before", "first", "after", "calibrated")


def run_one(folder: Path, mode: str) -> dict[str, Any]:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(folder), mode],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1:]}
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def _failed(s: dict[str, Any]) -> bool:
    return "error" in s


def _mm(s: dict[str, Any], key: str = "ate_sim3_m") -> str:
    if _failed(s):
        return "failed"
    v = s.get(key)
    return f"{1000 * v:.1f}" if isinstance(v, float) else "—"


def _wall(s: dict[str, Any]) -> str:
    return "failed" if _failed(s) else f"{s.get('wall_seconds', 0):.1f}"


def _gamma(s: dict[str, Any]) -> str:
    if _failed(s):
        return "failed"
    resp = s.get("response", {})
    gamma, est = resp.get("gamma"), resp.get("estimate") or {}
    if gamma is None:
        return "—"
    se = est.get("gamma_stderr")  # None when it was not finite
    return f"{gamma:.3f}" + ("" if se is None else f" ± {se:.3f}")


def _first_gamma(s: dict[str, Any]) -> float | None:
    value: float | None = s.get("response", {}).get("first_gamma")
    return value


def row(name: str, runs: dict[str, dict[str, Any]]) -> str:
    """One table row: the first γ̂ (the estimate before the refinement), the final one ± its
    standard error, then the four runs."""
    before, first, after, calibrated = (runs[m] for m in MODES)
    resp = after.get("response", {})
    g1 = _first_gamma(after)
    vig, vf = after.get("vignette", {}), first.get("vignette", {})

    def corner(v: dict[str, Any]) -> str:
        e = v.get("estimate")
        return f"{e['corner_factor']:.3f}" if isinstance(e, dict) else "—"

    return (
        f"| {name} | {'—' if g1 is None else f'{g1:.3f}'} | {_gamma(after)} "
        f"| {resp.get('passes', '—')} | {vig.get('converged_at_frame', '—')} "
        f"| {resp.get('refined_at_frame') or '—'} | {corner(vf)} | {corner(vig)} "
        f"| {_mm(before)} | {_mm(first)} | {_mm(after)} | {_mm(calibrated)} "
        f"| {before.get('segments', '—')}/{first.get('segments', '—')}/"
        f"{after.get('segments', '—')} "
        f"| {_wall(first)} | {_wall(after)} |"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="a built hard suite (manifest.json)")
    parser.add_argument("--size", action="append", default=None, help="only this WxH input")
    parser.add_argument("--preset", action="append", default=None, help="only this camera preset")
    parser.add_argument("--out", type=Path, default=Path("bench/results/vo_response.md"))
    parser.add_argument("--json-out", type=Path, default=None, help="every summary, as JSON")
    args = parser.parse_args()
    sizes = args.size or ["320x240", "192x144"]
    presets = args.preset or ["mild", "vignette"]
    manifest = json.loads((args.root / "manifest.json").read_text())
    cases: list[tuple[str, Path]] = []
    for seq in manifest["sequences"]:
        for inp in seq.get("inputs") or []:
            size = f"{inp['width']}x{inp['height']}"
            if size in sizes and inp["preset"] in presets:
                cases.append((inp["path"], args.root / inp["path"]))
    results: dict[str, dict[str, dict[str, Any]]] = {}
    for name, folder in sorted(cases, key=lambda c: (c[0].split("/")[-1], c[0])):
        results[name] = {m: run_one(folder, m) for m in MODES}
        print(row(name, results[name]), flush=True)
    if args.json_out is not None:
        atomic_write_json(args.json_out, results)
    threads = os.environ.get("RAYON_NUM_THREADS", "all cores")
    command = "python bench/bench_response.py " + " ".join(sys.argv[1:])
    lines = [
        *report_header("Online response estimate (hard suite)", command),
        f"- odometry threads: {threads}",
        "",
        "| input | γ̂ first | γ̂ final ± se | passes | converged at | refit at | corner first "
        "| corner final | ATE no response (mm) | ATE first γ̂ (mm) | ATE final (mm) "
        "| ATE calibrated (mm) | segments n/f/a | wall first (s) | wall final (s) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: "
        "| ---: | ---: | ---: |",
    ]
    lines += [row(name, runs) for name, runs in results.items()]
    failures = [
        f"- {name} {m}: {' '.join(r[m]['error']) or 'no message'}"
        for name, r in results.items()
        for m in MODES
        if _failed(r[m])
    ]
    if failures:
        lines += ["", "Failed child runs (their cells read `failed`):", *failures]
    for preset in presets:
        for size in sizes:
            picked = [r for n, r in results.items() if n.endswith(f"{size}_{preset}")]
            ate = {
                m: [1000 * r[m]["ate_sim3_m"] for r in picked if "ate_sim3_m" in r[m]]
                for m in MODES
            }
            if all(len(v) == len(picked) for v in ate.values()) and picked:
                cells = ", ".join(
                    f"{m} {statistics.mean(v):.1f} / {statistics.median(v):.1f}"
                    for m, v in ate.items()
                )
                walls = {m: [r[m].get("wall_seconds", 0.0) for r in picked] for m in MODES}
                lines.append(
                    f"\n{preset} {size}: ATE mean / median (mm): {cells}; wall per run mean "
                    f"(s): first {statistics.mean(walls['first']):.2f}, final "
                    f"{statistics.mean(walls['after']):.2f}"
                )
        mine = [r["after"] for n, r in results.items() if n.endswith(preset)]
        first = [_first_gamma(a) for a in mine]
        final = [a.get("response", {}).get("gamma") for a in mine]  # none when it failed
        if all(g is not None for g in first + final) and first:
            for label, gs in (("first", first), ("final", final)):
                v = np.asarray(gs, dtype=np.float64)
                lines.append(
                    f"\n{preset} γ̂ {label}: {v.min():.2f}-{v.max():.2f}, median "
                    f"{np.median(v):.3f}, mean {v.mean():.3f}, sd {v.std(ddof=1):.3f} (n={len(v)})"
                )
    print("\n".join(lines))
    atomic_write_text(args.out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
