"""Figures: PNG output through the object API, labelled axes, legends, no pyplot."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from srvo.eval import AteResult, ate, read_tum
from srvo.eval.plots import ate_figure, save_ate_plot, trajectory_figure

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def reference_result(trajectory_dir: Path) -> AteResult:
    gt = read_tum(trajectory_dir / "fr2_desk_groundtruth.txt", duplicate_timestamps="first")
    est = read_tum(trajectory_dir / "fr2_desk_ORB_kf_mono.txt", duplicate_timestamps="first")
    return ate(gt, est, align_method="sim3")


def test_save_ate_plot_writes_a_png(tmp_path: Path, reference_result: AteResult) -> None:
    path = save_ate_plot(reference_result, tmp_path / "ate.png", label="ORB-SLAM mono")
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert len(data) > 20_000


def test_ate_figure_axes_are_labelled(reference_result: AteResult) -> None:
    fig = ate_figure(reference_result)
    top, view3d, errors = fig.axes
    assert (top.get_xlabel(), top.get_ylabel()) == ("x (m)", "y (m)")
    assert view3d.get_zlabel() == "z (m)"  # type: ignore[attr-defined]
    assert (errors.get_xlabel(), errors.get_ylabel()) == ("time (s)", "position error (m)")
    for ax in fig.axes:
        assert ax.get_legend() is not None
    legend = top.get_legend()
    assert legend is not None
    labels = [text.get_text() for text in legend.get_texts()]
    assert "ground truth" in labels
    assert top.get_aspect() == 1.0
    assert "RMSE 0.007729" in fig.get_suptitle()


def test_trajectory_figure_with_several_estimates(
    tmp_path: Path, reference_result: AteResult
) -> None:
    fig = trajectory_figure(
        reference_result.gt_positions,
        {"sim3": reference_result.est_positions, "shifted": reference_result.est_positions + 0.05},
        plane="xz",
        title="two runs",
    )
    assert fig.axes[0].get_xlabel() == "x (m)"
    assert fig.axes[0].get_ylabel() == "z (m)"
    fig.savefig(tmp_path / "two.png")
    assert (tmp_path / "two.png").read_bytes().startswith(PNG_SIGNATURE)


def test_plots_do_not_import_pyplot() -> None:
    code = (
        "import sys, matplotlib\n"
        "backend = matplotlib.rcParams._get_backend_or_none()\n"
        "import srvo.eval.plots\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "assert matplotlib.rcParams._get_backend_or_none() == backend\n"
    )
    src = str(Path(__file__).resolve().parents[2] / "python")
    subprocess.run([sys.executable, "-c", code], check=True, env={"PYTHONPATH": src})
