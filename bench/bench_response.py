"""The online response estimate on the ``hard`` suite, to bench/results/vo_response.md.

Run: ``python bench/bench_response.py HARD_ROOT`` (a built ``hard`` suite, e.g. by
``bench/bench_vo.py ROOT --suite hard``). Every ``mild`` and ``vignette`` input at the chosen
sizes runs as ``srvo vo --no-photometric --online-vignette`` twice, in child processes on the
same engine binary: without the response estimate (``online_response=False``: exactly the
code before it, the online vignette alone) and with it; and once with the folder's true
``pcalib.txt`` / ``vignette.png`` for reference. Per run: ``γ̂`` (and its standard error),
where the estimate converged, the vignette's corner factor, the ATE over all frames (every
segment Sim(3)-aligned on its own) and fps.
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

from bench_data import report_header  # type: ignore[import-not-found]

CHILD = r"""
import json, sys
from srvo.vo import run_odometry
mode = sys.argv[2]
run = run_odometry(
    sys.argv[1],
    photometric=mode == "calibrated",
    online_vignette=mode != "calibrated",
    online_response=mode == "after",
)
print(json.dumps(run.summary))
"""

MODES = ("before", "after", "calibrated")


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


def _mm(s: dict[str, Any], key: str = "ate_sim3_m") -> str:
    v = s.get(key)
    return f"{1000 * v:.1f}" if isinstance(v, float) else "—"


def row(name: str, runs: dict[str, dict[str, Any]]) -> str:
    """One table row: γ̂ ± its standard error (``se(1/γ)·γ²``), then before / after."""
    before, after, calibrated = (runs[m] for m in MODES)
    resp = after.get("response", {})
    est = resp.get("estimate") or {}
    gamma = resp.get("gamma")
    g = f"{gamma:.3f} ± {est['slope_stderr'] * gamma**2:.3f}" if gamma else "—"
    vig, vb = after.get("vignette", {}), before.get("vignette", {})

    def corner(v: dict[str, Any]) -> str:
        e = v.get("estimate")
        return f"{e['corner_factor']:.3f}" if isinstance(e, dict) else "—"

    return (
        f"| {name} | {g} | {resp.get('source', '—')} | {vig.get('converged_at_frame', '—')} "
        f"| {corner(vb)} | {corner(vig)} | {_mm(before)} | {_mm(after)} | {_mm(calibrated)} "
        f"| {before.get('segments', '—')}/{after.get('segments', '—')} "
        f"| {before.get('fps', 0):.1f} | {after.get('fps', 0):.1f} |"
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
        args.json_out.write_text(json.dumps(results, indent=1, sort_keys=True))
    threads = os.environ.get("RAYON_NUM_THREADS", "all cores")
    command = "python bench/bench_response.py " + " ".join(sys.argv[1:])
    lines = [
        *report_header("Online response estimate (hard suite)", command),
        f"- odometry threads: {threads}",
        "",
        "| input | γ̂ ± se | response | converged at | corner before | corner after "
        "| ATE before (mm) | ATE after (mm) | ATE calibrated (mm) | segments b/a "
        "| fps before | fps after |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    lines += [row(name, runs) for name, runs in results.items()]
    for preset in presets:
        for size in sizes:
            picked = [r for n, r in results.items() if n.endswith(f"{size}_{preset}")]
            b = [r["before"]["ate_sim3_m"] for r in picked if "ate_sim3_m" in r["before"]]
            a = [r["after"]["ate_sim3_m"] for r in picked if "ate_sim3_m" in r["after"]]
            if b and a:
                lines.append(
                    f"\n{preset} {size}: mean ATE before {1000 * statistics.mean(b):.1f} mm, "
                    f"after {1000 * statistics.mean(a):.1f} mm; median "
                    f"{1000 * statistics.median(b):.1f} / {1000 * statistics.median(a):.1f} mm"
                )
    print("\n".join(lines))
    args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
