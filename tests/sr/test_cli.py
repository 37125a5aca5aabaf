"""``srvo export``, ``srvo sr`` and ``srvo experiment table1`` end to end."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from srvo.cli import main
from srvo.data.degrade import DegradeConfig, degrade_sequence
from srvo.data.sequence import Sequence

pytestmark = pytest.mark.usefixtures("torch_threads")


def test_export_command(
    tiny_runs: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, result = tiny_runs["lr"]
    out = tmp_path / "m.onnx"
    assert main(["export", str(result.last), str(out)]) == 0
    assert out.is_file() and "max |onnxruntime - torch|" in capsys.readouterr().out
    assert main(["export", str(tmp_path / "missing.pt"), str(out)]) == 1
    assert "no such checkpoint" in capsys.readouterr().err


def test_sr_command(exported: dict[str, Path], sr_data: Path, tmp_path: Path) -> None:
    lr_seq = tmp_path / "lr"
    degrade_sequence(sr_data / "seq_02", lr_seq, DegradeConfig(320, 240, noise=0.004, seed=1))
    out = tmp_path / "sr"
    code = main(["sr", str(lr_seq), str(out), "--method", "onnx", "--model", str(exported["lr"])])
    assert code == 0
    seq, src = Sequence(out), Sequence(lr_seq)
    assert len(seq) == len(src) == 3
    assert seq.frame(0).shape == (528, 704) and seq.frame(0).dtype == np.uint8
    assert seq.calibration.camera.width == 704
    np.testing.assert_allclose(seq.timestamps_secs, src.timestamps_secs)
    assert (out / "groundtruth.txt").read_text() == (lr_seq / "groundtruth.txt").read_text()
    seq.close()
    src.close()
    assert main(["sr", str(lr_seq), str(out), "--method", "median_bicubic"]) == 1  # exists
    assert main(["sr", str(lr_seq), str(out), "--method", "median_bicubic", "--overwrite"]) == 0
    bad = ["sr", str(lr_seq), str(tmp_path / "x"), "--method", "onnx", "--model", "none.onnx"]
    assert main(bad) == 1


def test_table1_command(exported: dict[str, Path], sr_data: Path, tmp_path: Path) -> None:
    weights = tmp_path / "weights"
    weights.mkdir()
    shutil.copy(exported["paper"], weights / "paper.onnx")
    out = tmp_path / "t1"
    args = ["experiment", "table1", str(sr_data), "--out", str(out), "--weights", str(weights)]
    args += ["--frames-per-sequence", "1", "--model", f"tiny lr={exported['lr']}"]
    assert main(args) == 0
    rows = list(csv.DictReader((out / "table1.csv").read_text().splitlines()))
    methods = {(r["lr_size"], r["method"]) for r in rows}
    assert ("320x240", "tiny lr") in methods and ("192x144", "tiny lr") not in methods
    assert ("192x144", "paper (Eq. 5-6)") in methods
    assert ("320x240", "switching median + bicubic") in methods
    bicubic = {r["lr_size"]: float(r["psnr_db"]) for r in rows if r["method"] == "bicubic (noisy)"}
    median = {
        r["lr_size"]: float(r["psnr_db"]) for r in rows if r["method"].startswith("switching")
    }
    assert all(median[k] > bicubic[k] for k in bicubic)
    assert "| method | precision | PSNR (dB)" in (out / "table1.md").read_text()


def test_export_int8_command(
    tiny_runs: dict, sr_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, result = tiny_runs["lr"]
    out = tmp_path / "q.onnx"
    args = ["export", str(result.last), str(out), "--int8", "--data", str(sr_data)]
    assert main([*args, "--calib-frames", "2", "--check-frames", "1"]) == 0
    text = capsys.readouterr().out
    assert "q.int8.onnx: int8" in text
    assert (tmp_path / "q.int8.onnx").exists() == text.rstrip().endswith("kept")
    assert main(["export", str(result.last), str(out), "--int8"]) == 1  # no --data


def test_sr_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sr", "--list"]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines()}
    assert "any input size to any output size" in lines["median_lanczos"]
    assert "only ×11/5 (320x240 → 704x528) with input sides multiples of 5" in lines["fast"]
    assert main(["sr"]) == 1  # neither --list nor SEQ OUT
    assert "needs SEQ and OUT" in capsys.readouterr().err
