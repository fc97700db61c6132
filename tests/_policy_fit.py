"""Shared by the policy's test files: a handful of a task's windows as one batch, and fitting the tiny
model to it with plain AdamW (no Trainer), recording every loss term along the way."""

from __future__ import annotations

import torch

from grmg.policy import PolicyConfig, PolicyModel
from grmg.policy.losses import policy_loss, training_forward
from grmg.policy.train_task import PolicyTask


def handful(task: PolicyTask, count: int = 6) -> dict:
    """``count`` windows spread over the task's dataset, collated (text embedded)."""
    ds = task.dataset()
    return task.collate([ds[i] for i in range(0, len(ds), max(1, len(ds) // count))][:count])


def fit_batch(config: PolicyConfig, batch: dict, steps: int, lr: float = 3e-3) -> list[dict[str, float]]:
    """{"total", term...} after each step of fitting a freshly seeded model to ``batch``."""
    torch.manual_seed(0)
    model = PolicyModel(config).train()
    opt = torch.optim.AdamW(model.parameters(), lr=lr)
    history = []
    for _ in range(steps):
        total, terms = policy_loss(training_forward(model, batch, config), batch, config)
        opt.zero_grad()
        total.backward()
        opt.step()
        history.append({"total": total.item(), **{k: v.item() for k, v in terms.items()}})
    return history
