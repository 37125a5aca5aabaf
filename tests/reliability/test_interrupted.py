"""Interrupted runs: a command killed (SIGKILL) or interrupted (Ctrl-C) mid-way leaves every
input and earlier output as it was, and the rerun succeeds without ``--overwrite`` trouble."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from srvo.data.degrade import DegradeConfig, degrade_sequence
from srvo.data.suites import build_suite
from srvo.data.synth import SynthConfig, synthesize
from srvo.outputs import MARKER

_TIMEOUT_SECS = 60.0


def _start(*args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.Popen(
        [sys.executable, "-m", "srvo", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=_default_sigint,
    )


def _default_sigint() -> None:
    """Gives the child the default Ctrl-C disposition, whatever the tests inherited.

    A shell without job control starts background commands (``make test &`` in a script)
    with SIGINT ignored, and Python then installs no KeyboardInterrupt handler: the child
    would run to completion instead of being interrupted (seen as exit 0 instead of 130).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _staging(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f".{out.name}.srvo-tmp-*"))


def _kill_when_writing(proc: subprocess.Popen[str], out: Path, sig: signal.Signals) -> str:
    """Waits until the staging folder of ``out`` holds a few frames, then sends ``sig``."""
    _wait_for_stagings([proc], out, 1)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=_TIMEOUT_SECS)
    return err


def _wait_for_stagings(procs: list[subprocess.Popen[str]], out: Path, n: int) -> list[Path]:
    """Waits until ``n`` staging folders of ``out`` each hold a few frames (every process in
    ``procs`` still running)."""
    deadline = time.monotonic() + _TIMEOUT_SECS
    while time.monotonic() < deadline:
        for proc in procs:
            if proc.poll() is not None:
                pytest.fail(f"finished before it could be interrupted: {proc.communicate()}")
        writing = [s for s in _staging(out) if s.is_dir() and len(list(s.rglob("*.png"))) >= 3]
        if len(writing) >= n:
            return writing
        time.sleep(0.02)
    for proc in procs:
        proc.kill()
    pytest.fail(f"fewer than {n} staging folders appeared")


def tree_checksums(root: Path) -> dict[str, str]:
    """SHA-256 of every file under ``root`` by relative path (folders as ``dir``)."""
    return {
        p.relative_to(root).as_posix(): "dir"
        if p.is_dir()
        else hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
    }


def _others(root: Path) -> dict[str, str]:
    """Checksums of everything but staging folders."""
    return {k: v for k, v in tree_checksums(root).items() if ".srvo-tmp-" not in k}


def test_killed_synth_leaves_nothing_and_reruns(tmp_path: Path) -> None:
    out = tmp_path / "seq"
    proc = _start("synth", str(out), "--size", "48x36", "--frames", "5000")
    _kill_when_writing(proc, out, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()  # never half-written under its real name
    assert _staging(out)  # the killed run's leftovers, hidden
    proc = _start("synth", str(out), "--size", "48x36", "--frames", "3")
    _, err = proc.communicate(timeout=_TIMEOUT_SECS)
    assert proc.returncode == 0, err
    assert not _staging(out)  # cleaned by the rerun
    assert (out / MARKER).is_file()
    assert len(list((out / "images").iterdir())) == 3


def test_two_writers_of_one_output_leave_each_other_alone(tmp_path: Path) -> None:
    # A second `srvo synth` of the same folder started while the first runs used to delete the
    # first one's staging folder as "left behind", and the first then committed a sequence
    # without its camera.txt. Now each keeps its own folder, the first to finish commits, the
    # other is refused at commit with a clear error, and nothing is left behind.
    out = tmp_path / "seq"
    frames = "4000"
    first = _start("synth", str(out), "--size", "48x36", "--frames", frames)
    _wait_for_stagings([first], out, 1)
    second = _start("synth", str(out), "--size", "48x36", "--frames", frames)
    writing = _wait_for_stagings([first, second], out, 2)
    assert all((s / "camera.txt").is_file() for s in writing)  # neither deleted the other's
    results = [(p.wait(timeout=_TIMEOUT_SECS), p.communicate()[1]) for p in (first, second)]
    codes = sorted(code for code, _ in results)
    assert codes[0] == 0 and codes[1] != 0, results
    refused = next(err for code, err in results if code != 0)
    assert "exists" in refused and "Traceback" not in refused
    assert (out / "camera.txt").is_file() and (out / MARKER).is_file()
    assert len(list((out / "images").iterdir())) == int(frames)
    assert not _staging(out)  # the refused run removed its folder and both lock files are gone


def test_ctrl_c_during_degrade_overwrite_keeps_the_old_output(tmp_path: Path) -> None:
    source, low = tmp_path / "seq", tmp_path / "low"
    synthesize(source, SynthConfig(frames=400, width=48, height=36))
    degrade_sequence(source, low, DegradeConfig(24, 18, seed=1))
    before = _others(tmp_path)
    proc = _start("degrade", str(source), str(low), "--size", "24x18", "--seed", "2", "--overwrite")
    err = _kill_when_writing(proc, low, signal.SIGINT)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not _staging(low)  # Ctrl-C lets the run clean up after itself
    assert tree_checksums(tmp_path) == before


def test_killed_suite_overwrite_keeps_a_consistent_manifest(tmp_path: Path) -> None:
    out = tmp_path / "suite"
    build_suite("tiny", out, frames=2)
    before = _others(tmp_path)
    proc = _start("suite", "tiny", str(out), "--frames", "300", "--overwrite")
    _kill_when_writing(proc, out, signal.SIGKILL)
    assert _others(tmp_path) == before  # old suite intact: manifest matches its recordings
    proc = _start("suite", "tiny", str(out), "--frames", "3", "--overwrite")
    _, err = proc.communicate(timeout=_TIMEOUT_SECS)
    assert proc.returncode == 0, err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["frames_override"] == 3
    for entry in manifest["sequences"]:
        for rec in entry["inputs"]:
            assert len(list((out / rec["path"] / "images").iterdir())) == 3
    assert not _staging(out)


def test_json_outputs_are_strict_and_atomic(tmp_path: Path) -> None:
    # metrics.json / run.json go through atomic_write_json: a NaN metric (an RPE with too few
    # frames, say) is written as null, so strict JSON readers (jq, JavaScript) accept the file.
    from srvo.outputs import atomic_write_json

    path = tmp_path / "metrics.json"
    atomic_write_json(path, {"ate": float("nan"), "rpe": [1.0, float("inf")], "n": 3})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text, parse_constant=lambda c: pytest.fail(c)) == {
        "ate": None,
        "rpe": [1.0, None],
        "n": 3,
    }
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]  # no temporary left
