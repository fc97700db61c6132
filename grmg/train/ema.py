"""Exponential moving average of a model's weights, the weights GR-MG uses at inference.

After n previous updates the effective decay is d_n = min(decay, (1 + n) / (10 + n)) (diffusers'
EMAModel default) unless warmup is off; each parameter then moves as
ema <- d_n * ema + (1 - d_n) * param. The warmup matters for short runs: with a flat 0.999 the EMA
of a 1000-step run is still a third made of the random initialisation. Buffers (e.g. norm
statistics) are copied, not averaged.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    def __init__(self, model: nn.Module, decay: float = 0.999, warmup: bool = True):
        self.decay = decay
        self.warmup = warmup
        self.num_updates = 0
        self.model = copy.deepcopy(model).eval().requires_grad_(False)

    def current_decay(self) -> float:
        if not self.warmup:
            return self.decay
        return min(self.decay, (1 + self.num_updates) / (10 + self.num_updates))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        weight = 1.0 - self.current_decay()
        ema_params = list(self.model.parameters())
        params = [p.detach() for p in model.parameters()]
        if len(ema_params) != len(params):
            raise ValueError(f"EMA tracks {len(ema_params)} parameters but the model has {len(params)}")
        torch._foreach_lerp_(ema_params, params, weight)
        for ema_b, b in zip(self.model.buffers(), model.buffers(), strict=True):
            ema_b.copy_(b)
        self.num_updates += 1

    def state_dict(self) -> dict:
        """Counters only: the averaged weights are saved as the checkpoint's model.safetensors."""
        return {"num_updates": self.num_updates, "decay": self.decay, "warmup": self.warmup}

    def load_state_dict(self, state: dict) -> None:
        self.num_updates = int(state["num_updates"])
