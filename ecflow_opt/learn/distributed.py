"""Data-parallel training over processes (PyTorch DDP): one rank per process, gloo on CPUs, NCCL on GPUs.

A global batch of B samples is split into K equal slices, one per rank; each rank computes the mean loss of its
slice and DDP averages the gradients, so the update is the gradient of the mean over the global batch, as in
one process. Every rank draws the diffusion timesteps and noise of the *whole* global batch from the same seeded
generator and keeps its own rows (``rows``), so K processes follow the single-process run's loss curve up to
floating-point summation order.

Two ways in: ``launch(fn, K, ...)`` spawns K local processes (``ecflow train --nproc K``); under ``torchrun``
(``RANK``, ``WORLD_SIZE``, ``MASTER_ADDR`` and ``MASTER_PORT`` set) :func:`join_from_environment` joins the group
that torchrun set up, on one or several machines.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.distributed as dist

from ..errors import InvalidInputError

LOCALHOST = "127.0.0.1"  # spawned ranks talk over the loopback interface only


@dataclass(frozen=True)
class Ranks:
    """This process's place among the training processes."""

    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        """Whether this rank writes logs, checkpoints and the release."""
        return self.rank == 0

    def rows(self, batch_size: int) -> tuple[int, int]:
        """(first row, global batch size): this rank's slice of a global batch of ``batch_size``."""
        if batch_size % self.world:
            raise InvalidInputError(f"batch_size {batch_size} must be a multiple of the {self.world} processes")
        return self.rank * (batch_size // self.world), batch_size


def backend_for(device: torch.device) -> str:
    """NCCL for CUDA devices, gloo otherwise."""
    return "nccl" if device.type == "cuda" else "gloo"


def current() -> Ranks:
    """The ranks of the initialised process group, or a single process."""
    if dist.is_available() and dist.is_initialized():
        return Ranks(dist.get_rank(), dist.get_world_size())
    return Ranks()


def join_from_environment(device: torch.device) -> Ranks:
    """Join the process group that ``torchrun`` describes in the environment (no-op for a single process)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend_for(device))
    return current()


def mean_over_ranks(values: list[float], device: torch.device) -> list[float]:
    """The mean of each value over the ranks (each rank's mean over its equal slice -> the global mean)."""
    ranks = current()
    if ranks.world == 1:
        return list(values)
    t = torch.tensor(values, dtype=torch.float64, device=device)
    dist.all_reduce(t)
    return (t / ranks.world).tolist()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((LOCALHOST, 0))
        return int(s.getsockname()[1])


def _entry(rank: int, fn: Callable, world: int, port: int, backend: str, args: tuple, kwargs: dict) -> None:
    os.environ.update({"MASTER_ADDR": LOCALHOST, "MASTER_PORT": str(port), "RANK": str(rank),
                       "WORLD_SIZE": str(world), "LOCAL_RANK": str(rank)})
    dist.init_process_group(backend, rank=rank, world_size=world)
    try:
        fn(*args, **kwargs)
    finally:
        dist.destroy_process_group()


def launch(fn: Callable, nproc: int, device: torch.device, *args, **kwargs) -> None:
    """Run ``fn(*args, **kwargs)`` in ``nproc`` spawned processes joined in one process group on this machine
    (a rank that fails stops the others and raises here)."""
    import torch.multiprocessing as mp

    if int(nproc) != nproc or nproc < 2:
        raise InvalidInputError(f"launch needs at least 2 processes, got {nproc!r}")
    if device.type == "cuda" and torch.cuda.device_count() < nproc:
        raise InvalidInputError(f"{nproc} processes need {nproc} GPUs, this machine has {torch.cuda.device_count()}")
    mp.spawn(_entry, args=(fn, int(nproc), _free_port(), backend_for(device), args, kwargs), nprocs=int(nproc),
             join=True)
