"""Training checkpoints: everything a resumed run needs to continue where the last one stopped.

A training checkpoint is an inference checkpoint (grmg/checkpoint.py) plus `train_state/`:

    model_raw.safetensors          the optimised weights (model.safetensors holds their EMA)
    state.json, state.safetensors  step, optimizer and scheduler state dicts, EMA counters, data
                                   position; tensors in safetensors, structure in JSON (grmg/train/tree.py)

No generator state is stored because none is carried from one step to the next: the trainer seeds
the global generators from (seed, step, rank) before every step and each dataset item from (seed,
position) (grmg/train/sampler.py). The step is therefore the whole random state, and a run can even
resume with a different number of processes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from grmg.checkpoint import (
    MODEL_FILE,
    RAW_MODEL_FILE,
    TRAIN_STATE,
    checkpoint_config,
    cpu_copy,
    read_config,
    step_dir,
    write_checkpoint,
)
from grmg.train.config import TrainConfig
from grmg.train.ema import EMA
from grmg.train.tree import load_tree, save_tree


@dataclass
class TrainingState:
    """The objects a training checkpoint captures, built fresh by the trainer before a restore."""

    model: nn.Module  # unwrapped from DDP
    ema: EMA
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler


def save_training_checkpoint(
    run_dir: Path,
    parts: TrainingState,
    step: int,
    task_name: str,
    model_config: dict,
    train_config: TrainConfig,
    dataset_size: int,
    world_size: int,
) -> Path:
    state = {
        "step": step,
        "optimizer": parts.optimizer.state_dict(),
        "scheduler": parts.scheduler.state_dict(),
        "ema": parts.ema.state_dict(),
        "data": {"seed": train_config.seed, "position": step * train_config.batch_size, "dataset_size": dataset_size},
        "world_size": world_size,
    }

    def write_train_state(folder: Path) -> None:
        (folder / TRAIN_STATE).mkdir()
        raw = {k: cpu_copy(v) for k, v in parts.model.state_dict().items()}
        save_file(raw, str(folder / TRAIN_STATE / RAW_MODEL_FILE), metadata={"format": "pt"})
        save_tree(folder / TRAIN_STATE, "state", state)

    config = checkpoint_config(task_name, model_config, step, train_config.to_json())
    return write_checkpoint(step_dir(run_dir, step), config, parts.ema.model.state_dict(), extra=write_train_state)


def restore_training_state(
    folder: Path, parts: TrainingState, train_config: TrainConfig, dataset_size: int
) -> tuple[int, list[str]]:
    """Load a training checkpoint into freshly built objects; return (step, changed config fields)."""
    config = read_config(folder)
    saved = TrainConfig.from_json(config["train"], source=str(folder / "config.json"))
    changed = train_config.check_resumable_from(saved, str(folder))
    state = load_tree(folder / TRAIN_STATE, "state")
    if state["data"]["dataset_size"] != dataset_size:
        raise ValueError(
            f"cannot resume from {folder}: it was trained on a dataset of {state['data']['dataset_size']} samples, "
            f"this one has {dataset_size}, so the data order would differ"
        )
    device = str(next(parts.model.parameters()).device)
    parts.model.load_state_dict(load_file(str(folder / TRAIN_STATE / RAW_MODEL_FILE), device=device))
    parts.ema.model.load_state_dict(load_file(str(folder / MODEL_FILE), device=device))
    parts.ema.load_state_dict(state["ema"])
    parts.optimizer.load_state_dict(state["optimizer"])
    parts.scheduler.load_state_dict(state["scheduler"])
    return int(state["step"]), changed
