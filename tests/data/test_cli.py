"""The command line: synth → degrade → info, and one-line errors with exit code 1."""

from __future__ import annotations

from pathlib import Path

import pytest

from srvo.cli import main
from srvo.data.sequence import Sequence


def test_synth_degrade_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    hr, lr = tmp_path / "hr", tmp_path / "lr"
    assert (
        main(
            [
                "synth",
                str(hr),
                "--frames",
                "3",
                "--size",
                "128x96",
                "--scene",
                "open",
                "--seed",
                "2",
            ]
        )
        == 0
    )
    assert (
        main(["degrade", str(hr), str(lr), "--size", "64x48", "--noise", "0.01", "--seed", "1"])
        == 0
    )
    assert main(["info", str(lr)]) == 0
    out = capsys.readouterr().out
    assert (
        "3 frames 128x96 of 'open'" in out
        and "salt-and-pepper 1.00 %" in out
        and "ground truth: 3 poses" in out
    )
    assert Sequence(lr).frame(0).shape == (48, 64)
    hidden = tmp_path / "hidden"
    args = ["degrade", str(hr), str(hidden), "--size", "64x48", "--camera", "vignette"]
    assert main([*args, "--exposure", "hide"]) == 0
    assert Sequence(hidden).exposures_ms is None
    assert Sequence(lr).exposures_ms is not None


def test_errors_are_one_line_and_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["degrade", str(tmp_path / "missing"), str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("srvo degrade: error: sequence folder not found")
    (tmp_path / "hr").mkdir()
    assert main(["synth", str(tmp_path / "hr"), "--frames", "1", "--size", "32x32"]) == 1
    assert "exists" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["synth", str(tmp_path / "x"), "--size", "big"])


def test_suite_supersample_reaches_the_manifest(tmp_path: Path) -> None:
    import json

    out = tmp_path / "tiny"
    assert main(["suite", "tiny", str(out), "--frames", "2", "--supersample", "2"]) == 0
    assert json.loads((out / "manifest.json").read_text())["supersample"] == 2
    with pytest.raises(SystemExit):
        main(["suite", "tiny", str(tmp_path / "bad"), "--supersample", "0"])
    assert not (tmp_path / "bad").exists()
