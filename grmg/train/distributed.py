"""Process-group setup for DistributedDataParallel, from torchrun's environment variables.

`torchrun --nproc_per_node N ...` sets RANK, LOCAL_RANK and WORLD_SIZE; without them the run is a
single process. The backend is nccl when training on cuda and gloo on CPU. A process group that the
caller already initialised is used as it is (and left for the caller to destroy).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int | None = None  # None when not distributed
    owns_group: bool = False  # True when this code created the process group (and must destroy it)

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def launch_env() -> tuple[int, int, int] | None:
    """(rank, world_size, local_rank) from torchrun's variables, or None for a single process."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return None
    try:
        return int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"]), int(os.environ.get("LOCAL_RANK", "0"))
    except KeyError as e:
        missing = e.args[0]
        raise RuntimeError(f"WORLD_SIZE is set but {missing} is not: launch multi-process runs with torchrun") from None


def init_distributed(device_type: str) -> DistInfo:
    """Join (or reuse) the process group; single-process runs get a DistInfo of one."""
    if dist.is_available() and dist.is_initialized():
        local = int(os.environ.get("LOCAL_RANK", dist.get_rank()))
        return DistInfo(dist.get_rank(), dist.get_world_size(), local, owns_group=False)
    env = launch_env()
    if env is None:
        return DistInfo()
    rank, world_size, local_rank = env
    if device_type == "cuda":
        torch.cuda.set_device(local_rank)
    dist.init_process_group(backend="nccl" if device_type == "cuda" else "gloo", rank=rank, world_size=world_size)
    return DistInfo(rank, world_size, local_rank, owns_group=True)


def _all_reduce(values: torch.Tensor, info: DistInfo, op: dist.ReduceOp) -> torch.Tensor:
    """``values`` reduced over the ranks with ``op`` (a copy; ``values`` itself without DDP)."""
    if info.distributed:
        values = values.clone()
        dist.all_reduce(values, op=op)
    return values


def all_reduce_mean(values: torch.Tensor, info: DistInfo) -> torch.Tensor:
    return _all_reduce(values, info, dist.ReduceOp.SUM) / info.world_size if info.distributed else values


def all_reduce_max(values: torch.Tensor, info: DistInfo) -> torch.Tensor:
    return _all_reduce(values, info, dist.ReduceOp.MAX)


def mean_over_ranks(values: torch.Tensor) -> torch.Tensor:
    """``all_reduce_mean`` over the current process group, whoever created it; the identity without
    one. For losses that must normalise by a global count (grmg/policy/losses.py)."""
    if not (dist.is_available() and dist.is_initialized()):
        return values
    return all_reduce_mean(values, DistInfo(world_size=dist.get_world_size()))


def barrier(info: DistInfo) -> None:
    if info.distributed:
        dist.barrier()


def shutdown(info: DistInfo) -> None:
    if info.owns_group and dist.is_initialized():
        dist.destroy_process_group()
