"""What a model must provide to be trained by `Trainer`: the contract between models and the loop.

The loop owns optimisation, EMA, data order, checkpoints, logging and DDP; a task owns everything
model-specific. Randomness in `loss` (noise, timesteps, dropout masks) must come from the global
generators (torch, NumPy, `random`) or generators seeded from them: the trainer seeds them from
(seed, step, rank) before every step, which is what makes a resumed run repeat an uninterrupted one.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import Dataset, default_collate


def move_to(batch: Any, device: torch.device) -> Any:
    """Tensors of a nested batch moved to `device`; everything else (e.g. prompt strings) kept."""
    if isinstance(batch, torch.Tensor):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, Mapping):
        return {k: move_to(v, device) for k, v in batch.items()}
    if isinstance(batch, list | tuple):
        moved = [move_to(v, device) for v in batch]
        return type(batch)(*moved) if hasattr(batch, "_fields") else type(batch)(moved)
    return batch


class TrainTask(abc.ABC):
    """Subclass with a model, a dataset and a loss. `name` is recorded in checkpoints."""

    name: str = "task"

    @abc.abstractmethod
    def model_config(self) -> dict[str, Any]:
        """JSON-able settings that rebuild the architecture (saved as config.json's "model")."""

    @abc.abstractmethod
    def build_model(self) -> nn.Module:
        """A freshly initialised model (called after the trainer seeded the RNGs, identically on every rank)."""

    @abc.abstractmethod
    def dataset(self) -> Dataset:
        """A map-style dataset with `__len__`; items pass through `collate` to form a batch."""

    @abc.abstractmethod
    def loss(self, model: nn.Module, batch: Any) -> tuple[torch.Tensor, Mapping[str, torch.Tensor | float]]:
        """(scalar loss averaged over the batch, metrics to log). Call `model(...)` exactly once: under DDP
        `model` is the DistributedDataParallel wrapper, whose forward arms the gradient all-reduce."""

    def collate(self, samples: list[Any]) -> Any:
        return default_collate(samples)

    def to_device(self, batch: Any, device: torch.device) -> Any:
        return move_to(batch, device)

    def sample(self, ema_model: nn.Module, step: int, out_dir: Path) -> None:  # noqa: B027 (optional hook)
        """Optional periodic hook (rank 0 only, every `sample_every` steps and at the end): e.g. save a
        grid of generated images or evaluate on held-out data with the EMA weights (in eval mode)."""
