"""``srvo experiment resolution`` and ``table2`` on the tiny suite: Dask equals serial, caching,
resumption after a kill, a worker killed mid-cell, failed cells kept with their reasons.

The engine is deterministic, so a distributed run must give exactly the serial results except
for the timings (:data:`srvo.experiments.cells.TIMING_FIELDS`).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from srvo.cli import main
from srvo.errors import UnsafeOutputError
from srvo.experiments import executions, open_experiment_folder, read_sequences, run_cells
from srvo.experiments.cells import TIMING_FIELDS
from srvo.experiments.resolution import resolution_cells
from srvo.experiments.table2 import DEFAULT_METHODS, table2_cells

pytest.importorskip("distributed")

_QUICK = tuple(m for m in DEFAULT_METHODS if m.label in ("LR", "bicubic", "fast"))


def _stable(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in results]


def test_table2_on_a_local_cluster_equals_the_serial_run(
    tiny_suite: Path, tmp_path: Path, client: Any
) -> None:
    cells = table2_cells(read_sequences(tiny_suite), _QUICK, repeats=2)
    assert len(cells) == 2 * 3 * 2  # two recordings x three methods x two repeats
    serial, stats = run_cells(
        cells, open_experiment_folder(tmp_path / "serial", "table2"), serial=True
    )
    assert (stats.cached, stats.computed) == (0, len(cells))
    cache = open_experiment_folder(tmp_path / "dask", "table2")
    distributed, _ = run_cells(cells, cache, client=client)
    assert _stable(distributed) == _stable(serial)
    assert len({r["worker"] for r in distributed}) == 2  # both workers took cells
    by_method = {r["cell"]["method"]: r for r in serial}
    # 88x66 is below the odometry's 3-level pyramid and 'fast' serves x11/5, x11/3 only: both
    # are recorded as errors with their reasons, never dropped.
    assert by_method["LR"]["status"] == "error" and "pyramid" in by_method["LR"]["reason"]
    assert by_method["fast"]["status"] == "error" and "11/5" in by_method["fast"]["reason"]
    assert by_method["bicubic"]["status"] in ("ok", "failed")
    assert all(r["reason"] for r in serial if r["status"] != "ok")
    # Repeats differ in their noise seed, so they are distinct cells.
    assert len({c.key for c in cells}) == len(cells)
    # A rerun computes nothing.
    again, stats = run_cells(cells, cache, client=client)
    assert (stats.cached, stats.computed) == (len(cells), 0)
    assert again == distributed
    assert len(executions(cache)) == len(cells)


def test_resolution_cli_on_a_local_cluster_equals_the_serial_run(
    tiny_suite: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "res"
    argv = ["experiment", "resolution", str(tiny_suite), str(out), "--widths", "96,176"]
    assert main([*argv, "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert "2 cell(s) computed, 0 from the cache" in printed
    for name in (
        "resolution.md",
        "resolution.csv",
        "resolution_heatmap.png",
        "resolution_curves.png",
    ):
        assert (out / name).is_file()
    cells = resolution_cells(read_sequences(tiny_suite), (96, 176))
    serial, _ = run_cells(
        cells, open_experiment_folder(tmp_path / "serial", "resolution"), serial=True
    )
    cached = [json.loads((out / "cells" / f"{c.key}.json").read_text()) for c in cells]
    assert _stable(cached) == _stable(serial)
    small, full = serial
    # 96x72 halves once (48x36 has fewer than 2400 px): 2 pyramid levels, fewer than 3.
    assert small["status"] == "error" and "pyramid" in small["reason"]
    assert full["status"] in ("ok", "failed") and full["ate_rmse_m"] is not None
    assert "96x72" in (out / "resolution.md").read_text()
    # A rerun is free.
    assert main([*argv, "--serial"]) == 0
    assert "0 cell(s) computed, 2 from the cache" in capsys.readouterr().out
    assert len(executions(out / "cells")) == 2


def test_a_worker_killed_mid_cell_is_retried(tiny_suite: Path, tmp_path: Path, client: Any) -> None:
    paper = tuple(m for m in DEFAULT_METHODS if m.label == "paper")  # ~2 s cells: time to kill
    cells = table2_cells(read_sequences(tiny_suite), paper)
    cache = open_experiment_folder(tmp_path / "kill", "table2")
    done: dict[str, Any] = {}

    def experiment() -> None:
        done["results"], done["stats"] = run_cells(cells, cache, client=client)

    thread = threading.Thread(target=experiment)
    thread.start()
    victim = None
    deadline = time.monotonic() + 60
    while victim is None and time.monotonic() < deadline:
        started = set(executions(cache))
        finished = {p.stem for p in cache.glob("*.json")}
        running = started - finished
        processing = {w: ks for w, ks in client.processing().items() if ks}
        if running and processing:
            pids = client.run(os.getpid)
            for worker in processing:
                victim = (worker, pids[worker], running)
                os.kill(pids[worker], signal.SIGKILL)
                break
        time.sleep(0.05)
    assert victim is not None, "no cell was seen running"
    thread.join(timeout=120)
    assert not thread.is_alive()
    results = done["results"]
    assert [r["key"] for r in results] == [c.key for c in cells]
    assert all(r["status"] in ("ok", "failed") for r in results)
    log = executions(cache)
    assert len(log) > len(cells)  # the killed cell ran again
    assert max(log.count(key) for key in victim[2]) >= 2


def test_an_interrupted_run_resumes_without_recomputing(tiny_suite: Path, tmp_path: Path) -> None:
    out = tmp_path / "t2"
    argv = [
        "experiment",
        "table2",
        str(tiny_suite),
        str(out),
        "--serial",
        "--methods",
        "bicubic,median+bicubic",
        "--repeats",
        "2",
    ]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    process = subprocess.Popen(
        [sys.executable, "-m", "srvo", *argv],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    cache = out / "cells"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(cache.glob("*.json"))) < 2:
        time.sleep(0.02)
    process.kill()  # SIGKILL: no cleanup, as a power cut
    process.wait()
    finished = {p.stem for p in cache.glob("*.json")}
    assert 2 <= len(finished) < 8, "the run should have been killed part-way"
    assert main(argv) == 0
    log = executions(cache)
    assert all(log.count(key) == 1 for key in finished)  # finished cells were not recomputed
    assert len({p.stem for p in cache.glob("*.json")}) == 8
    assert not (out / "table2.md").read_text().count("Traceback")


def test_bad_inputs(tiny_suite: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    foreign = tmp_path / "thesis"
    foreign.mkdir()
    (foreign / "chapter1.tex").write_text("not srvo's")
    with pytest.raises(UnsafeOutputError, match="not written by srvo"):
        open_experiment_folder(foreign, "table2")
    assert [p.name for p in foreign.iterdir()] == ["chapter1.tex"]
    open_experiment_folder(tmp_path / "res", "resolution")
    with pytest.raises(UnsafeOutputError, match="another kind"):
        open_experiment_folder(tmp_path / "res", "table2")
    t2 = ["experiment", "table2", str(tiny_suite), str(tmp_path / "x"), "--serial"]
    assert main([*t2, "--methods", "SRGAN"]) == 1
    assert "unknown --methods" in capsys.readouterr().err
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"junk")
    assert main([*t2, "--model", f"SRCNN={bad}"]) == 1
    assert "bad.onnx" in capsys.readouterr().err
    assert main(["experiment", "resolution", str(tmp_path / "none"), str(tmp_path / "y")]) == 1
    assert "not found" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: exit code 2
        main(["experiment", "resolution", str(tiny_suite), str(tmp_path / "y"), "--widths", "15"])
    assert "multiples of 4" in capsys.readouterr().err


def test_a_row_can_name_its_sr_precision(
    tiny_suite: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paper = next(m for m in DEFAULT_METHODS if m.label == "paper")
    named = paper.at("fp32")
    assert (named.label, named.precision) == ("paper@fp32", "fp32")
    cells = table2_cells(read_sequences(tiny_suite), (paper, named), sizes=((88, 66),))
    auto_cells = [c for c in cells if c.method == "paper"]
    assert auto_cells and all(c.extra == {} for c in auto_cells)  # "auto" keys are unchanged
    assert {c.extra.get("sr_precision") for c in cells if c.method == "paper@fp32"} == {"fp32"}
    assert len({c.key for c in cells}) == len(cells)
    results, _ = run_cells(cells, open_experiment_folder(tmp_path / "p", "table2"), serial=True)
    by_method = {r["cell"]["method"]: r for r in results}
    # No int8 paper file is shipped, so "auto" runs the fp32 file: the same bytes.
    assert by_method["paper"]["status"] == by_method["paper@fp32"]["status"] != "error"
    assert by_method["paper"]["ate_rmse_m"] == by_method["paper@fp32"]["ate_rmse_m"]
    assert by_method["paper@fp32"]["sr_precision"] == "fp32"
    assert by_method["paper"]["sr_backend"] == by_method["paper@fp32"]["sr_backend"] is not None
    with pytest.raises(ValueError, match="no SR model"):
        next(m for m in DEFAULT_METHODS if m.label == "LR").at("bf16")
    t2 = ["experiment", "table2", str(tiny_suite), str(tmp_path / "x"), "--serial"]
    assert main([*t2, "--methods", "paper@fp16"]) == 1
    assert "unknown SR precision" in capsys.readouterr().err


def test_learned_rows_keep_one_backend_across_a_resumed_run(
    tiny_suite: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``auto`` is measured once per grid and stored, so a resumed run (a new process, which
    would measure again) computes its cells on the backend the finished ones used."""
    pytest.importorskip("openvino")
    from srvo.experiments.sr_backend import CHOICES_FILE, BackendChoices
    from srvo.sr import backends

    # Two backends as close as they are for some models here: which one measures faster
    # depends on the machine's state at the moment.
    faster = {"now": "onnxruntime"}

    def close_race(session: Any, x: Any) -> float:
        return 0.5 if session.backend == faster["now"] else 1.0

    monkeypatch.setattr(backends, "_time_session", close_race)
    monkeypatch.setattr(backends, "_CHOSEN", {})  # nothing remembered from earlier tests
    paper = next(m for m in DEFAULT_METHODS if m.label == "paper")
    entries = read_sequences(tiny_suite)
    out = tmp_path / "t2"
    cache = open_experiment_folder(out, "table2")
    first = table2_cells(entries, (paper,), repeats=2, backends=BackendChoices(out))
    chosen = {c.extra["sr_backend"] for c in first}
    assert chosen == {"onnxruntime"}  # one backend for the whole row, measured once
    faster["now"] = "openvino"
    monkeypatch.setattr(backends, "_CHOSEN", {})  # a new process remembers nothing
    resumed = table2_cells(entries, (paper,), repeats=2, backends=BackendChoices(out))
    assert [c.key for c in resumed] == [c.key for c in first]
    # ... where measuring again would have picked the other backend: other cells, other keys.
    monkeypatch.setattr(backends, "_CHOSEN", {})
    (out / CHOICES_FILE).rename(tmp_path / "kept.json")
    again = table2_cells(entries, (paper,), repeats=2, backends=BackendChoices(out))
    assert {c.extra["sr_backend"] for c in again} == {"openvino"}
    assert not {c.key for c in again} & {c.key for c in first}
    (tmp_path / "kept.json").replace(out / CHOICES_FILE)
    results, _ = run_cells(first[:1], cache, serial=True)
    assert results[0]["status"] != "error"
    assert results[0]["sr_backend"] == "onnxruntime"  # the cell ran what its key says

    def no_measuring(session: Any, x: Any) -> float:
        raise AssertionError("a named backend is not measured")

    monkeypatch.setattr(backends, "_time_session", no_measuring)
    monkeypatch.setattr(backends, "_CHOSEN", {})
    named = table2_cells(entries, (paper,), backends=BackendChoices(tmp_path / "n", "openvino"))
    assert {c.extra["sr_backend"] for c in named} == {"openvino"}
    with pytest.raises(ValueError, match="unknown backend"):
        BackendChoices(out, "tensorrt")
    (out / CHOICES_FILE).write_text("{half a record")
    with pytest.raises(ValueError, match=r"sr_backends\.json"):
        BackendChoices(out)
    assert (out / CHOICES_FILE).read_text() == "{half a record"  # left for the user to judge


def test_table2_report_names_the_sr_backend(tiny_suite: Path, tmp_path: Path) -> None:
    out = tmp_path / "t2"
    argv = ["experiment", "table2", str(tiny_suite), str(out), "--serial", "--methods", "paper"]
    assert main([*argv, "--sr-backend", "onnxruntime"]) == 0
    assert "SR backends: paper onnxruntime." in (out / "table2.md").read_text()
    results = [json.loads(p.read_text()) for p in (out / "cells").glob("*.json")]
    assert results and {r["cell"]["extra"]["sr_backend"] for r in results} == {"onnxruntime"}


def test_a_result_cached_before_backends_were_pinned_is_reused_for_its_own_backend(
    tiny_suite: Path, tmp_path: Path
) -> None:
    from srvo.experiments.sr_backend import BackendChoices
    from srvo.sr.backends import available_backends

    paper = next(m for m in DEFAULT_METHODS if m.label == "paper")
    entries = read_sequences(tiny_suite)[:1]
    out = tmp_path / "t2"
    cache = open_experiment_folder(out, "table2")
    unpinned = table2_cells(entries, (paper,))[:1]
    assert "sr_backend" not in unpinned[0].extra  # how cells were keyed before
    (old,), _ = run_cells(unpinned, cache, serial=True)
    ran = old["sr_backend"]
    other = "openvino" if ran == "onnxruntime" else "onnxruntime"
    same = table2_cells(entries, (paper,), backends=BackendChoices(out, ran))[:1]
    (reused,), stats = run_cells(same, cache, serial=True)
    assert (stats.cached, stats.computed) == (1, 0)
    assert reused["ate_rmse_m"] == old["ate_rmse_m"] and reused["adopted_from"] == old["key"]
    assert reused["key"] == same[0].key and (cache / f"{same[0].key}.json").is_file()
    assert (cache / f"{old['key']}.json").is_file()  # the old record is left as it was
    if other in available_backends():
        switched = table2_cells(entries, (paper,), backends=BackendChoices(out, other))[:1]
        (fresh,), stats = run_cells(switched, cache, serial=True)
        assert (stats.cached, stats.computed) == (0, 1) and fresh["sr_backend"] == other
    assert executions(cache).count(old["key"]) == 1
