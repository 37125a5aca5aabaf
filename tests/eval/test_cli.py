"""``srvo ate`` / ``srvo rpe`` through a parser built with add_eval_subcommands."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from srvo.eval.cli import add_eval_subcommands, run_ate, run_rpe

FR1_GT = "freiburg1_xyz-groundtruth.txt"
FR1_EST = "freiburg1_xyz-ORB_kf_mono.txt"


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="srvo")
    add_eval_subcommands(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def _files(trajectory_dir: Path, gt: str = FR1_GT, est: str = FR1_EST) -> list[str]:
    return [str(trajectory_dir / gt), str(trajectory_dir / est)]


@pytest.mark.parametrize(
    ("align", "rmse", "scale"),
    [("sim3", 0.009755, 1.1056223637), ("paper", 0.009756, 1.1064494192), ("se3", 0.024302, 1.0)],
)
def test_ate_json(
    trajectory_dir: Path, capsys: pytest.CaptureFixture[str], align: str, rmse: float, scale: float
) -> None:
    args = _parse(["ate", *_files(trajectory_dir), "--align", align, "--json"])
    assert args.func is run_ate
    assert run_ate(args) == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("rmse", "mean", "median", "std", "min", "max", "scale", "pairs", "completeness"):
        assert key in summary
    assert summary["align"] == align
    assert round(summary["rmse"], 6) == rmse
    assert round(summary["scale"], 10) == scale
    assert summary["pairs"] == 32
    assert summary["completeness"] == pytest.approx(32 / 3000)
    assert summary["failed"] is True  # keyframes only: 1 % of the 100 Hz GT frames


def test_ate_text_and_plot(
    trajectory_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("matplotlib")
    plot = tmp_path / "ate.png"
    files = _files(trajectory_dir, "fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt")
    options = ["--plot", str(plot), "--max-diff", "0.01", "--min-completeness", "0"]
    # The TUM fr2/desk ground truth repeats one timestamp: refused unless asked to keep the first.
    refused = _parse(["ate", *files, *options])
    assert refused.func(refused) == 1
    assert "does not increase" in capsys.readouterr().err
    args = _parse(["ate", *files, *options, "--duplicate-timestamps", "first"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "rmse  0.007729 m" in out
    assert "118" in out
    assert "(ok)" in out
    assert plot.read_bytes().startswith(b"\x89PNG")


def test_rpe_json(trajectory_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = _parse(["rpe", *_files(trajectory_dir), "--delta", "2", "--align", "sim3", "--json"])
    assert args.func is run_rpe
    assert run_rpe(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["delta"] == 2
    assert summary["pairs"] == 32
    assert summary["rpe_pairs"] == 15
    assert summary["align"] == "sim3"
    for part, unit in (("trans", "m"), ("rot", "deg")):
        assert summary[part]["unit"] == unit
        for key in ("rmse", "mean", "median", "std", "min", "max"):
            assert summary[part][key] >= 0.0


def test_rpe_text(trajectory_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = _parse(["rpe", *_files(trajectory_dir)])
    assert args.align == "none"
    assert run_rpe(args) == 0
    out = capsys.readouterr().out
    assert "RPE w.r.t. translation (m)" in out
    assert "RPE w.r.t. rotation angle (deg)" in out


def test_errors_exit_1_with_a_message(
    trajectory_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "missing.tum"
    assert run_ate(_parse(["ate", str(trajectory_dir / FR1_GT), str(missing)])) == 1
    assert "missing.tum" in capsys.readouterr().err
    bad = tmp_path / "bad.tum"
    bad.write_text("1 2 3\n")
    assert run_rpe(_parse(["rpe", str(trajectory_dir / FR1_GT), str(bad)])) == 1
    assert "bad.tum:1: expected 8 entries" in capsys.readouterr().err
    args = _parse(["ate", *_files(trajectory_dir), "--max-diff", "0"])
    assert run_ate(args) == 1
    assert "no matching timestamps" in capsys.readouterr().err


def test_unknown_alignment_is_rejected_by_argparse(trajectory_dir: Path) -> None:
    with pytest.raises(SystemExit):
        _parse(["ate", *_files(trajectory_dir), "--align", "umeyama"])
