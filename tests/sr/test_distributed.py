"""DistributedDataParallel: two CPU processes on gloo, launched by torchrun."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

# Two local ranks started by torchrun; the program and its arguments follow.
_TORCHRUN = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--standalone"]


def _env(**extra: str) -> dict[str, str]:
    """The ranks' environment: one thread each, no warnings on stderr."""
    return {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore", **extra}


def test_torchrun_two_gloo_processes(sr_data: Path, tmp_path: Path) -> None:
    out = tmp_path / "ddp"
    cmd = [
        *_TORCHRUN,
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
    done = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.count("best validation PSNR") == 2  # both ranks finished
    ckpt = torch.load(out / "last.pt", weights_only=True)
    assert ckpt["epoch"] == 1
    assert len(ckpt["history"]) == 2
    assert all(row["loss"] > 0 for row in ckpt["history"])  # the all-reduced mean over ranks


_PROBE = """
import os

import torch
import torch.distributed as dist
from srvo.sr import distributed
from srvo.sr.distributed import all_reduce_sum, barrier, cleanup, setup

info = setup("cpu")
stats = torch.tensor([1.0, float(info.rank)], dtype=torch.float64)
all_reduce_sum(info, stats)
barrier(info)
cleanup(info)
held = len(distributed._HELD)
line = f"rank {info.rank} sum {stats.tolist()} held {held} initialized {dist.is_initialized()}"
# One file per rank: the ranks share stdout, and their writes interleave there.
with open(os.path.join(os.environ["PROBE_OUT"], f"rank{info.rank}.txt"), "w") as f:
    f.write(line)
"""


def test_collectives_keep_their_works_past_cleanup(tmp_path: Path) -> None:
    """The helpers reduce across ranks and keep their works (and tensors) referenced after the
    group is destroyed, so no gloo worker thread frees a Python tensor at interpreter exit."""
    probe = tmp_path / "probe.py"
    probe.write_text(_PROBE)
    cmd = [*_TORCHRUN, str(probe)]
    out = tmp_path / "out"
    out.mkdir()
    env = _env(PROBE_OUT=str(out))
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [(out / f"rank{r}.txt").read_text() for r in (0, 1)]
    assert lines == [
        "rank 0 sum [2.0, 1.0] held 2 initialized False",
        "rank 1 sum [2.0, 1.0] held 2 initialized False",
    ]


def test_helpers_are_no_ops_in_one_process() -> None:
    from srvo.sr import distributed

    info = distributed.setup("cpu")
    assert not info.distributed
    stats = torch.ones(2)
    before = len(distributed._HELD)
    distributed.all_reduce_sum(info, stats)
    distributed.barrier(info)
    distributed.cleanup(info)
    assert stats.tolist() == [1.0, 1.0]
    assert len(distributed._HELD) == before
