"""Learning-rate schedule: linear warmup, then a half cosine down to a floor.

The multiplier is a pure function of the step so that a resumed run reproduces it exactly; the
scheduler's saved state is only its step counter (the function is rebuilt from the config).
"""

from __future__ import annotations

import math

import torch
from torch.optim.lr_scheduler import LambdaLR

from grmg.train.config import TrainConfig


def lr_multiplier(step: int, warmup_steps: int, total_steps: int, min_ratio: float) -> float:
    """Factor on the base lr for the optimizer step with index `step` (0 = the first update).

    Warmup reaches 1 on its last step, (step + 1) / warmup_steps, so the first update is not wasted
    at lr 0; the cosine then runs from 1 at `warmup_steps` to `min_ratio` at `total_steps`.
    """
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    span = max(1, total_steps - warmup_steps)
    progress = min(1.0, (step - warmup_steps) / span)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def make_scheduler(optimizer: torch.optim.Optimizer, config: TrainConfig) -> LambdaLR:
    def factor(step: int) -> float:
        return lr_multiplier(step, config.warmup_steps, config.steps, config.min_lr_ratio)

    return LambdaLR(optimizer, factor)
