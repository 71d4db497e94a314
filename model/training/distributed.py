"""Process-group setup for multi-process training under ``torchrun``.

``torchrun`` sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR`` and
``MASTER_PORT``; when they are present training joins the group (gloo on CPU, nccl on CUDA),
wraps the network in ``DistributedDataParallel`` and shards batches with a
``DistributedSampler``. Without them it is a single process (rank 0 of 1).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from seg2reg.service.core.errors import InvalidParameterError


@dataclass(frozen=True)
class DistributedContext:
    """Where this process stands.

    Attributes:
        rank: global rank (0 writes checkpoints and logs).
        world_size: number of processes.
        local_rank: rank on this node (selects the CUDA device).
        device: the torch device this process trains on.
        initialised: this context created the process group (and must destroy it).
    """

    rank: int
    world_size: int
    local_rank: int
    device: torch.device
    initialised: bool

    @property
    def is_main(self) -> bool:
        """True on the process that writes files."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        """True when a process group is in use (even with world size 1)."""
        return dist.is_available() and dist.is_initialized()

    def barrier(self) -> None:
        """Wait for every process (no-op without a process group)."""
        if self.distributed:
            dist.barrier()

    def any_true(self, flag: bool) -> bool:
        """True when ``flag`` is true on any process (so all of them stop together)."""
        if not self.distributed:
            return flag
        value = torch.tensor([1.0 if flag else 0.0], device=self.device)
        dist.all_reduce(value, op=dist.ReduceOp.MAX)
        return bool(value.item() > 0)

    def close(self) -> None:
        """Destroy the process group if this context created it."""
        if self.initialised and dist.is_initialized():
            dist.destroy_process_group()


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``auto`` → CUDA (device ``local_rank``) when available, else CPU; ``cuda`` → ``cuda:local_rank``.

    Raises:
        InvalidParameterError: CUDA was asked for but is not available.
    """
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise InvalidParameterError(f"device {name!r} requested but CUDA is not available")
    if name == "cuda":
        name = f"cuda:{local_rank}"
    return torch.device(name)


def setup(device_name: str) -> DistributedContext:
    """Join the ``torchrun`` process group when its environment is set; pick the device."""
    if "WORLD_SIZE" not in os.environ or "RANK" not in os.environ:
        return DistributedContext(0, 1, 0, resolve_device(device_name), initialised=False)
    rank, world_size = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = resolve_device(device_name, local_rank)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    initialised = False
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo", rank=rank, world_size=world_size)
        initialised = True
    return DistributedContext(rank, world_size, local_rank, device, initialised)
