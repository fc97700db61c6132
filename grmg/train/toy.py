"""A real, tiny training task for the machinery itself: an MLP regressing a fixed random function.

It trains in milliseconds per step on a CPU, so the tests (resume equivalence, DDP) and anyone
checking a multi-process setup can run the full loop quickly:

    torchrun --nproc_per_node 2 -m grmg.train.launch grmg.train.toy:ToyRegression --out runs/toy --steps 200

Its dataset draws input noise inside `__getitem__` and its model uses dropout, so both kinds of
randomness the trainer must reproduce on resume are exercised.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from torch import nn
from torch.utils.data import Dataset

from grmg.train.task import TrainTask


class ToyDataset(Dataset):
    """Fixed inputs and targets y = sin(x A) b; each read adds fresh Gaussian noise to the input."""

    def __init__(self, size: int = 64, in_dim: int = 8, noise: float = 0.05, seed: int = 1234):
        g = torch.Generator().manual_seed(seed)
        self.x = torch.randn(size, in_dim, generator=g)
        a, b = torch.randn(in_dim, 16, generator=g), torch.randn(16, 2, generator=g) / 4
        self.y = torch.sin(self.x @ a) @ b
        self.noise = noise

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {"x": self.x[i] + self.noise * torch.randn(self.x.shape[1]), "y": self.y[i]}


def build_toy_model(config: dict) -> nn.Module:
    return nn.Sequential(
        nn.Linear(config["in_dim"], config["hidden"]),
        nn.LayerNorm(config["hidden"]),
        nn.GELU(),
        nn.Dropout(config["dropout"]),
        nn.Linear(config["hidden"], config["out_dim"]),
    )


class ToyRegression(TrainTask):
    name = "toy"

    def __init__(self, size: int = 64, hidden: int = 32, dropout: float = 0.1):
        self.size = size
        self.config = {"in_dim": 8, "hidden": hidden, "out_dim": 2, "dropout": dropout}

    def model_config(self) -> dict:
        return dict(self.config)

    def build_model(self) -> nn.Module:
        return build_toy_model(self.config)

    def dataset(self) -> Dataset:
        return ToyDataset(self.size, self.config["in_dim"])

    def loss(self, model: nn.Module, batch: dict) -> tuple[torch.Tensor, dict]:
        pred = model(batch["x"])
        return nn.functional.mse_loss(pred, batch["y"]), {"mae": (pred - batch["y"]).abs().mean()}

    def sample(self, ema_model: nn.Module, step: int, out_dir: Path) -> None:
        """Write the EMA model's noise-free training MSE (the toy's stand-in for an image grid)."""
        data = ToyDataset(self.size, self.config["in_dim"])
        with torch.no_grad():
            mse = nn.functional.mse_loss(ema_model(data.x.to(next(ema_model.parameters()).device)).cpu(), data.y)
        out_dir.mkdir(parents=True, exist_ok=True)
        record = {"step": step, "ema_mse": mse.item(), "training": ema_model.training}
        (out_dir / f"step_{step:08d}.json").write_text(json.dumps(record))
