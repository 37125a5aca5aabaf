"""The installed wheel works without the source tree (slow: a release build; `-m slow`)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_wheel_runs_synth_and_sr_from_a_fresh_venv() -> None:
    if shutil.which("cargo") is None:
        pytest.fail("the wheel check needs the Rust toolchain")
    result = subprocess.run(
        [str(ROOT / ".ci" / "wheel-check")], capture_output=True, text=True, timeout=1800
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "wheel check passed" in result.stdout
