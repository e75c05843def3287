"""Data-parallel training with PyTorch's own DistributedDataParallel, started by torchrun.

    torchrun --nproc_per_node=2 -m lab train --data prepared/amass --out runs/amass.pt     # 2 CPU processes
    torchrun --nproc_per_node=8 -m lab train --data prepared/amass --device cuda ...        # 8 GPUs

torchrun starts N copies of the command and tells each its place through the environment
(``RANK``, ``LOCAL_RANK``, ``WORLD_SIZE``, ``MASTER_ADDR``/``MASTER_PORT``). ``init_from_env``
reads it and joins the process group (gloo on CPU, NCCL on CUDA, each process on GPU
``LOCAL_RANK``); without torchrun (``WORLD_SIZE`` unset or 1) it does nothing and
``lab.train.train`` runs exactly as a single process always has.

How ``lab.train.train`` uses a group of W processes (``DistContext``), in brief:

- every rank draws the *same* global batch of ``batch_size`` windows (clip, start, rotation,
  noise) from the same seeded generator, and builds only its share, rows
  ``rank * b .. (rank + 1) * b - 1`` with b = batch_size / W (``DistContext.rows``): the
  windows of one step are the single-process run's, split into disjoint parts. Drawing the
  indices of the whole batch costs microseconds; only a rank's own windows are read and computed.
- the model is wrapped in ``torch.nn.parallel.DistributedDataParallel``: its backward averages
  the gradients over the ranks. Each rank's loss is a mean over its b windows (every loss term
  of the lab except ``kl_mode="charbonnier_mean"``, which applies Psi to a batch mean, is a mean
  over windows of a per-window loss), so the average is the gradient of the loss over the global
  batch: the same step as one process with the same seed, up to float rounding (the test
  compares them).
- the logged figures are averaged over the ranks (``mean_over_ranks``: the global batch's
  loss); a non-finite loss on any rank stops every rank (``all_ranks``); only rank 0 shows a
  progress bar, prints and writes the checkpoint.
- windows continued by the model's own rollout (``TrainConfig.own_rollout``) are rolled out per
  rank: the first round(own_rollout * b) of each rank's windows, with noise from
  ``rank_generator(seed, step, rank)`` (a function of the step, so a resumed run draws the same).
  Such a run is reproducible for the same W, but differs from the single-process run.
"""

from __future__ import annotations

import gc
import hashlib
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

__all__ = ["DistContext", "init_from_env", "context", "close", "mean_over_ranks", "all_ranks", "rank_generator",
           "world_size_from_env"]


@dataclass(frozen=True)
class DistContext:
    """This process's place in a torchrun group of ``world_size`` processes."""

    rank: int
    world_size: int
    local_rank: int

    @property
    def main(self) -> bool:
        """Rank 0: the one that logs and writes."""
        return self.rank == 0

    def rows(self, batch_size: int) -> slice:
        """This rank's rows of a global batch of ``batch_size`` windows."""
        if batch_size % self.world_size:
            raise ValueError(f"batch_size {batch_size} is not divisible by the {self.world_size} processes; "
                             f"use a multiple of {self.world_size}")
        b = batch_size // self.world_size
        return slice(self.rank * b, (self.rank + 1) * b)

    def device(self, name: str) -> torch.device:
        """``name`` ("cpu", "cuda") as this rank's device: CUDA ranks use GPU ``local_rank``."""
        d = torch.device(name)
        return torch.device("cuda", self.local_rank) if d.type == "cuda" and d.index is None else d


def world_size_from_env() -> int:
    """``WORLD_SIZE`` as torchrun sets it (1 without torchrun)."""
    try:
        return int(os.environ.get("WORLD_SIZE", "1"))
    except ValueError:
        raise ValueError(f"WORLD_SIZE={os.environ['WORLD_SIZE']!r} is not a number") from None


def init_from_env(device: str = "cpu") -> DistContext | None:
    """Join torchrun's process group (gloo for "cpu", NCCL for "cuda"); None without torchrun.

    Idempotent: a second call returns the group already joined.
    """
    if world_size_from_env() <= 1:
        return None
    if not dist.is_initialized():
        cuda = torch.device(device).type == "cuda"
        if cuda:
            if not torch.cuda.is_available():
                raise RuntimeError("--device cuda, but torch sees no CUDA GPU on this machine")
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
        dist.init_process_group("nccl" if cuda else "gloo")
    return context()


def context() -> DistContext | None:
    """The group this process belongs to, or None (not started by torchrun, or a group of 1)."""
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() <= 1:
        return None
    return DistContext(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", dist.get_rank())))


def close() -> None:
    """Leave the process group (after the last collective call), all ranks together.

    The barrier matters: without it a rank that finishes first (every rank but 0, which still
    writes the checkpoint) tears down its gloo connections while rank 0's are live, and about one
    run in twenty aborted in that rank ("terminate called without an active exception").
    """
    if dist.is_available() and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()
        gc.collect()  # a DistributedDataParallel wrapper in a reference cycle frees its group now, not at exit


def _device_of_group() -> torch.device:
    # NCCL reduces tensors on the GPU, gloo on the CPU
    return torch.device("cuda", torch.cuda.current_device()) if dist.get_backend() == "nccl" else torch.device("cpu")


def mean_over_ranks(values: dict[str, float]) -> dict[str, float]:
    """Each value averaged over the ranks (every rank passes the same keys), float64."""
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=_device_of_group())
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return {k: float(v) for k, v in zip(keys, (t / dist.get_world_size()).tolist())}


def all_ranks(flag: bool) -> bool:
    """True where ``flag`` is true on every rank (so that all ranks take the same branch)."""
    t = torch.tensor([0.0 if flag else 1.0], device=_device_of_group())
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return float(t) == 0.0


def rank_generator(seed: int, step: int, rank: int) -> torch.Generator:
    """A generator for what each rank draws on its own at ``step`` (own rollouts), seeded by a
    hash of (seed, step, rank): reproducible, independent across ranks and steps, and needing
    no state in checkpoints."""
    h = hashlib.blake2b(f"lab.distributed/{seed}/{step}/{rank}".encode(), digest_size=8).digest()
    return torch.Generator().manual_seed(int.from_bytes(h, "little") & ((1 << 63) - 1))
