"""DistributedDataParallel: two CPU processes on gloo, launched by torchrun."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")


def test_torchrun_two_gloo_processes(sr_data: Path, tmp_path: Path) -> None:
    out = tmp_path / "ddp"
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--standalone",
        "-m",
        "srvo",
        "train",
        str(sr_data),
        str(out),
        "--model",
        "lr",
        "--lr-size",
        "192x144",
        "--model-arg",
        "features=4",
        "--model-arg",
        "layers=1",
        "--epochs",
        "2",
        "--patches-per-frame",
        "8",
        "--batch-size",
        "4",
        "--val-frames",
        "1",
        "--device",
        "cpu",
        "--threads",
        "1",
        "--no-progress",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.count("best validation PSNR") == 2  # both ranks finished
    ckpt = torch.load(out / "last.pt", weights_only=True)
    assert ckpt["epoch"] == 1
    assert len(ckpt["history"]) == 2
    assert all(row["loss"] > 0 for row in ckpt["history"])  # the all-reduced mean over ranks
