"""DistributedDataParallel set-up from the environment ``torchrun`` provides (torch only).

``torchrun --nproc_per_node=N -m srvo train ...`` (or ``python -m torch.distributed.run``)
sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` and the rendezvous variables; without them
training runs in one process. The backend is NCCL on CUDA and gloo on CPU; multi-node runs
work the same way (``--nnodes``, ``--rdzv-endpoint``).

Collectives go through :func:`all_reduce_sum` and :func:`barrier`, which keep each work (and
its tensor) referenced for the rest of the process. gloo runs collectives on its own C++ worker
threads, and a worker that drops the last reference to a tensor Python created takes the GIL
to free it. A barrier holds the works still in flight when it starts, and its worker lets go
of it only after the main thread may have returned from the barrier: a process that then exits
can reach interpreter shutdown first, and the worker's GIL request there aborts it ("terminate
called without an active exception", after both ranks had finished: 2 of 70 two-rank
trainings on a loaded 2-core machine; 0 of 100 with the works held). Held here, a worker's
release is only a decrement; the main thread frees the works when the interpreter clears this
module at exit, long after the last collective. (Destroying the group does not join gloo's
threads once a DistributedDataParallel has used it: something in torch keeps the group alive
until exit.)
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

__all__ = ["DistInfo", "all_reduce_sum", "barrier", "cleanup", "setup"]

# Every collective's work and tensors, kept for the life of the process (see the module doc).
_HELD: list[object] = []


@dataclass(frozen=True)
class DistInfo:
    """This process's place in the run.

    Attributes:
        rank: Global rank (0 in a single-process run).
        world_size: Number of processes.
        local_rank: Rank on this node (selects the CUDA device).
        device: The device this process trains on.
    """

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def distributed(self) -> bool:
        """Whether a process group is in use."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the process that validates, logs and writes checkpoints."""
        return self.rank == 0


def setup(device: str | None = None) -> DistInfo:
    """Initialises the process group when launched by torchrun; picks the device.

    Args:
        device: ``"cpu"``, ``"cuda"`` or ``None`` (CUDA when available).
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() if device is None else device.startswith("cuda")
    if use_cuda:
        dev = torch.device("cuda", local % max(1, torch.cuda.device_count()))
        torch.cuda.set_device(dev)
    else:
        dev = torch.device("cpu")
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    return DistInfo(rank, world, local, dev)


def all_reduce_sum(info: DistInfo, tensor: torch.Tensor) -> None:
    """Sums ``tensor`` over the ranks, in place, and waits for it (no-op in one process)."""
    if not info.distributed:
        return
    work = dist.all_reduce(tensor, async_op=True)
    if work is not None:
        work.wait()
    _HELD.append((work, tensor))


def barrier(info: DistInfo) -> None:
    """Waits until every rank arrives (no-op in one process)."""
    if not info.distributed:
        return
    work = dist.barrier(async_op=True)
    if work is not None:
        work.wait()
    _HELD.append(work)


def cleanup(info: DistInfo) -> None:
    """Destroys the process group if :func:`setup` created one (the held works stay)."""
    if info.distributed and dist.is_initialized():
        dist.destroy_process_group()
