"""The training loop every GR-MG model shares: AdamW, warmup + cosine, gradient clipping, EMA,
deterministic data order, atomic checkpoints, exact resume, JSONL log, progress bar, DDP.

    result = Trainer(task, TrainConfig(steps=2000, batch_size=32, lr=1e-4), "runs/goalgen").fit(resume=True)

Under `torchrun --nproc_per_node N` the same call trains with DistributedDataParallel (rank 0 logs,
samples and checkpoints); see grmg/train/launch.py.
"""

from __future__ import annotations

import math
import os
import random
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader
from tqdm import tqdm

from grmg.checkpoint import CHECKPOINTS, latest_checkpoint, list_checkpoints, prune
from grmg.train.config import TrainConfig
from grmg.train.distributed import DistInfo, all_reduce_max, all_reduce_mean, barrier, init_distributed, shutdown
from grmg.train.ema import EMA
from grmg.train.resume import TrainingState, resume_newest, save_training_checkpoint
from grmg.train.runlog import RunLog
from grmg.train.sampler import PositionDataset, StepBatchSampler, derive_seed
from grmg.train.schedule import make_scheduler
from grmg.train.stop import StopSignals, TrainingStopped
from grmg.train.task import TrainTask

_INIT_STREAM, _STEP_STREAM = 0x1417, 0x57E9
UNUSABLE = "unusable"  # <run>/checkpoints/unusable/: where a resume moves the checkpoints it had to skip


def seed_all(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed & 0xFFFFFFFF)
    torch.manual_seed(seed)


def _stop_signal(stop: StopSignals, info: DistInfo, device: torch.device) -> int | None:
    """The signal that asked this run to stop, if any; under DDP the largest any rank got, so that
    every rank stops at the same step."""
    if not info.distributed:
        return stop.requested
    return int(all_reduce_max(torch.tensor([stop.requested or 0], device=device), info).item()) or None


def unwrap(model: nn.Module) -> nn.Module:
    return model.module if isinstance(model, DistributedDataParallel) else model


def make_optimizer(model: nn.Module, config: TrainConfig, device: torch.device) -> torch.optim.AdamW:
    """AdamW with weight decay on weight matrices and kernels only, not on biases and norm gains."""
    params = [p for p in model.parameters() if p.requires_grad]
    groups = [
        {"params": [p for p in params if p.ndim >= 2], "weight_decay": config.weight_decay},
        {"params": [p for p in params if p.ndim < 2], "weight_decay": 0.0},
    ]
    return torch.optim.AdamW(groups, lr=config.lr, betas=config.betas, fused=device.type == "cuda")


@dataclass
class StepOutput:
    loss: torch.Tensor  # detached scalar
    grad_norm: torch.Tensor  # global L2 norm before clipping
    lr: float  # the learning rate this step used
    metrics: dict[str, torch.Tensor]


def train_step(
    model: nn.Module,
    task: TrainTask,
    batch,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    ema: EMA,
    grad_clip: float | None,
    precision: str = "fp32",
) -> StepOutput:
    """One optimisation step. Gradients are zeroed at the start, not the end, so they stay inspectable."""
    optimizer.zero_grad(set_to_none=True)
    device = next(model.parameters()).device
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
        loss, metrics = task.loss(model, batch)
    if loss.ndim != 0:
        raise ValueError(f"{task.name}.loss must return a scalar, got shape {tuple(loss.shape)}")
    loss.backward()
    params = [p for p in model.parameters() if p.grad is not None]
    if grad_clip is None:
        grad_norm = torch.nn.utils.get_total_norm([p.grad for p in params])
    else:
        grad_norm = torch.nn.utils.clip_grad_norm_(params, grad_clip)
    lr = optimizer.param_groups[0]["lr"]
    optimizer.step()
    scheduler.step()
    ema.update(unwrap(model))
    as_tensor = {k: torch.as_tensor(v, dtype=torch.float32, device=device).detach() for k, v in metrics.items()}
    return StepOutput(loss.detach().float(), grad_norm.detach(), lr, as_tensor)


@dataclass
class TrainResult:
    step: int
    model: nn.Module  # the optimised weights, unwrapped from DDP
    ema_model: nn.Module
    checkpoint: Path | None  # the newest checkpoint of the run (on every rank)
    run_dir: Path
    rank: int


class _Interval:
    """Sums of the logged quantities since the last log line."""

    def __init__(self) -> None:
        self.sums: dict[str, torch.Tensor] = {}
        self.count = 0
        self.start = time.perf_counter()

    def add(self, out: StepOutput) -> None:
        values = {"loss": out.loss, "grad_norm": out.grad_norm, **out.metrics}
        if self.sums and values.keys() != self.sums.keys():  # ranks all-reduce these by position
            raise ValueError(f"the task's metrics changed from {sorted(self.sums)} to {sorted(values)} between steps")
        for name, value in values.items():
            self.sums[name] = self.sums[name] + value if name in self.sums else value.clone()
        self.count += 1

    def means(self, info: DistInfo) -> dict[str, float]:
        names = sorted(self.sums)
        values = all_reduce_mean(torch.stack([self.sums[n].float() for n in names]) / self.count, info)
        return dict(zip(names, values.tolist(), strict=True))


class Trainer:
    def __init__(self, task: TrainTask, config: TrainConfig, run_dir: str | Path, progress: bool = True):
        self.task = task
        self.config = config
        self.run_dir = Path(run_dir)
        self.progress = progress
        self.log = RunLog(self.run_dir / "log.jsonl")

    def fit(self, resume: bool = False) -> TrainResult:
        cfg = self.config
        info = init_distributed(cfg.resolve_device().type)
        try:
            return self._fit(info, cfg.resolve_device(info.local_rank), resume)
        finally:
            shutdown(info)

    def _fit(self, info: DistInfo, device: torch.device, resume: bool) -> TrainResult:
        cfg, task = self.config, self.task
        seed_all(derive_seed(_INIT_STREAM, cfg.seed))
        model = task.build_model().to(device)
        ema = EMA(model, cfg.ema_decay, cfg.ema_warmup)
        optimizer = make_optimizer(model, cfg, device)
        scheduler = make_scheduler(optimizer, cfg)
        parts = TrainingState(model, ema, optimizer, scheduler)
        dataset = task.dataset()
        step = self._start_step(info, resume, parts, len(dataset))
        model.train()
        trained = model
        if info.distributed:
            trained = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
        loader = DataLoader(
            PositionDataset(dataset, cfg.seed),
            batch_sampler=StepBatchSampler(cfg.batch_size, step, cfg.steps, info.rank, info.world_size),
            num_workers=cfg.num_workers,
            collate_fn=task.collate,
            pin_memory=device.type == "cuda",
        )
        bar = tqdm(total=cfg.steps, initial=step, unit="step", disable=not (self.progress and info.is_main))
        interval = _Interval()
        with bar, StopSignals() as stop:
            for batch in loader:
                seed_all(derive_seed(_STEP_STREAM, cfg.seed, step, info.rank))
                batch = task.to_device(batch, device)
                out = train_step(trained, task, batch, optimizer, scheduler, ema, cfg.grad_clip, cfg.precision)
                step += 1
                interval.add(out)
                bar.update(1)
                if step % cfg.log_every == 0 or step == cfg.steps:
                    self._log(info, step, out.lr, interval, bar)
                    interval = _Interval()
                paused = time.perf_counter()  # checkpoints and samples do not count against samples/s
                periodic = step % cfg.ckpt_every == 0 or step == cfg.steps
                if info.is_main and periodic:
                    self._checkpoint(step, parts, len(dataset), info.world_size)
                if info.is_main and cfg.sample_every and (step % cfg.sample_every == 0 or step == cfg.steps):
                    task.sample(ema.model, step, self.run_dir / "samples")
                if step < cfg.steps and (signum := _stop_signal(stop, info, device)) is not None:  # else: done
                    if info.is_main and not periodic:
                        self._checkpoint(step, parts, len(dataset), info.world_size)
                    barrier(info)
                    raise TrainingStopped(signum, step, cfg.steps, latest_checkpoint(self.run_dir))
                interval.start += time.perf_counter() - paused
        barrier(info)
        return TrainResult(step, model, ema.model, latest_checkpoint(self.run_dir), self.run_dir, info.rank)

    def _start_step(self, info: DistInfo, resume: bool, parts: TrainingState, dataset_size: int) -> int:
        existing = list_checkpoints(self.run_dir)
        if existing and not resume:
            raise FileExistsError(
                f"{self.run_dir} already holds checkpoints (newest {existing[-1][1].name}): "
                "resume it (--resume) or train into a new folder"
            )
        if not resume:
            if info.is_main:
                self.log.truncate_after(0)
            return 0
        warn = (lambda message: tqdm.write(message, file=sys.stderr)) if info.is_main else (lambda message: None)
        resumed = resume_newest(self.run_dir, parts, self.config, dataset_size, warn)
        barrier(info)  # every rank has read its checkpoint before rank 0 moves or prunes any
        if not info.is_main:
            return resumed.step
        self.log.truncate_after(resumed.step)  # a run that never checkpointed usably keeps no log either
        self._set_aside([folder for folder, _ in resumed.skipped], warn)
        if resumed.folder is None:
            tqdm.write(f"resume: no complete checkpoint in {self.run_dir}, starting at step 0")
            return 0
        prune(self.run_dir, self.config.keep_checkpoints)  # also clears folders a crash left half-written
        note = f" (changed: {', '.join(resumed.changed)})" if resumed.changed else ""
        tqdm.write(f"resume: continuing {resumed.folder} at step {resumed.step}{note}")
        return resumed.step

    def _set_aside(self, folders: list[Path], warn: Callable[[str], None]) -> None:
        """Move checkpoints a resume skipped out of the run's list, so pruning counts only usable ones
        (the resumed one is never pruned for them) and they stay for inspection: those of this resume
        and the most recently set aside others, ``keep_checkpoints`` in all, so that resume after
        resume of a flaky disk cannot fill it."""
        if not folders:
            return
        aside = self.run_dir / CHECKPOINTS / UNUSABLE
        aside.mkdir(exist_ok=True)
        for folder in folders:
            shutil.rmtree(aside / folder.name, ignore_errors=True)  # one set aside by an earlier resume
            folder.rename(aside / folder.name)
            os.utime(aside / folder.name)  # when it was set aside: what "newest" means here
        by_age = sorted(aside.iterdir(), key=lambda p: p.stat().st_mtime_ns)
        for old in by_age[: -max(self.config.keep_checkpoints, len(folders))]:
            shutil.rmtree(old, ignore_errors=True)
        warn(f"resume: moved {len(folders)} unusable checkpoint(s) to {aside}")

    def _log(self, info: DistInfo, step: int, lr: float, interval: _Interval, bar: tqdm) -> None:
        means = interval.means(info)  # every rank takes part in the all-reduce
        if not math.isfinite(means["loss"]):
            raise FloatingPointError(f"{self.task.name}: loss is {means['loss']} at step {step}")
        if not info.is_main:
            return
        rate = interval.count * self.config.batch_size / max(time.perf_counter() - interval.start, 1e-9)
        loss = means.pop("loss")
        self.log.write({"step": step, "loss": loss, "lr": lr, "samples_per_s": rate, **means})
        bar.set_postfix(loss=f"{loss:.4g}", samples_s=f"{rate:.1f}")

    def _checkpoint(self, step: int, parts: TrainingState, dataset_size: int, world_size: int) -> None:
        name, model_config = self.task.name, self.task.model_config()
        save_training_checkpoint(self.run_dir, parts, step, name, model_config, self.config, dataset_size, world_size)
        prune(self.run_dir, self.config.keep_checkpoints)
