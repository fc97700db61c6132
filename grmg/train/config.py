"""The training loop's settings, shared by every model (the model's own settings live with the model).

`batch_size` is the *global* batch: under DDP each of the W ranks takes batch_size / W samples, so a
run's trajectory does not depend on how many processes train it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

from grmg.jsonconfig import JsonConfig

# Fields that only change how a run is observed or executed, not what it computes: a resumed run may
# change them. Every other field must match the checkpoint, or the resumed run would silently be a
# different run. `steps` may change too (extending a run), which re-stretches the cosine schedule.
RESUMABLE_CHANGES = frozenset(
    {"steps", "log_every", "ckpt_every", "sample_every", "keep_checkpoints", "num_workers", "device"}
)
PRECISIONS = ("fp32", "bf16")


@dataclass(frozen=True)
class TrainConfig(JsonConfig):
    steps: int = 1000
    batch_size: int = 32
    lr: float = 1e-4
    weight_decay: float = 0.01  # AdamW decoupled decay, applied to weight matrices only (ndim >= 2)
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 100  # linear from lr/warmup_steps to lr
    min_lr_ratio: float = 0.1  # cosine decay ends at lr * min_lr_ratio
    grad_clip: float | None = 1.0  # max global gradient L2 norm; None disables clipping
    ema_decay: float = 0.999
    ema_warmup: bool = True  # effective decay min(ema_decay, (1+n)/(10+n)) after n updates, as diffusers
    log_every: int = 50
    ckpt_every: int = 500
    sample_every: int = 0  # 0: never call the task's sample hook
    keep_checkpoints: int = 2
    seed: int = 0
    num_workers: int = 0
    device: str = "auto"  # auto: cuda when available, else cpu
    precision: str = "fp32"  # fp32 or bf16 (autocast on the forward/loss; weights and optimizer stay fp32)

    def __post_init__(self) -> None:
        positive = ("steps", "batch_size", "log_every", "ckpt_every", "keep_checkpoints")
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be at least 1, got {getattr(self, name)}")
        for name in ("warmup_steps", "sample_every", "num_workers"):
            if getattr(self, name) < 0:
                raise ValueError(f"TrainConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"TrainConfig.lr must be a positive number, got {self.lr}")
        if not 0.0 <= self.min_lr_ratio <= 1.0:
            raise ValueError(f"TrainConfig.min_lr_ratio must be in [0, 1], got {self.min_lr_ratio}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"TrainConfig.ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ValueError(f"TrainConfig.grad_clip must be positive or None, got {self.grad_clip}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"TrainConfig.precision must be one of {PRECISIONS}, got {self.precision!r}")
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))

    def resolve_device(self, local_rank: int | None = None) -> torch.device:
        """The device this process trains on. Under DDP (local_rank given) a cuda run uses the rank's own
        GPU whatever index `device` names, since torchrun gives every process the same arguments."""
        import torch  # here, not at the top: the CLI builds its flags from this module without torch

        if self.device == "auto":
            device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
        else:
            device = torch.device(self.device)
        if device.type == "cuda" and local_rank is not None:
            return torch.device("cuda", local_rank)
        return device

    def check_resumable_from(self, saved: TrainConfig, source: str) -> list[str]:
        """Raise if a field that changes the computation differs from the checkpoint's; list the others."""
        changed = [f.name for f in dataclasses.fields(self) if getattr(self, f.name) != getattr(saved, f.name)]
        fatal = [n for n in changed if n not in RESUMABLE_CHANGES]
        if fatal:
            detail = ", ".join(f"{n}: {getattr(saved, n)!r} -> {getattr(self, n)!r}" for n in fatal)
            raise ValueError(f"cannot resume from {source}: the run was trained with different settings ({detail})")
        return changed
