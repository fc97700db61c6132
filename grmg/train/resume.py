"""Training checkpoints: everything a resumed run needs to continue where the last one stopped.

A training checkpoint is an inference checkpoint (grmg/checkpoint.py) plus `train_state/`:

    model_raw.safetensors          the optimised weights (model.safetensors holds their EMA)
    state.json, state.safetensors  step, optimizer and scheduler state dicts, EMA counters, data
                                   position; tensors in safetensors, structure in JSON (grmg/train/tree.py)

No generator state is stored because none is carried from one step to the next: the trainer seeds
the global generators from (seed, step, rank) before every step and each dataset item from (seed,
position) (grmg/train/sampler.py). The step is therefore the whole random state, and a run can even
resume with a different number of processes.

Every weight file is checked against the checksum in config.json (grmg/checkpoint.py) and read
before anything is loaded into the model, so a corrupt checkpoint raises `CorruptCheckpoint` and
leaves the freshly built objects as they were: `resume_newest` then tries the previous checkpoint.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors.torch import save_file
from torch import nn

from grmg.checkpoint import (
    MODEL_FILE,
    RAW_MODEL_FILE,
    TRAIN_STATE,
    CorruptCheckpoint,
    checkpoint_config,
    checkpoint_problem,
    cpu_copy,
    list_checkpoints,
    read_config,
    read_weights,
    step_dir,
    verify_file,
    write_checkpoint,
)
from grmg.train.config import TrainConfig
from grmg.train.ema import EMA
from grmg.train.tree import load_tree, save_tree

STATE_TENSORS = "state.safetensors"  # what save_tree(folder, "state", ...) writes beside state.json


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
    """Load a training checkpoint into freshly built objects; return (step, changed config fields).

    A corrupt weight file raises `CorruptCheckpoint` before any of `parts` is touched."""
    config = read_config(folder)
    saved = TrainConfig.from_json(config["train"], source=str(folder / "config.json"))
    changed = train_config.check_resumable_from(saved, str(folder))
    device = str(next(parts.model.parameters()).device)
    verify_file(folder, f"{TRAIN_STATE}/{STATE_TENSORS}", config)
    state = load_tree(folder / TRAIN_STATE, "state", device)
    if state["data"]["dataset_size"] != dataset_size:
        raise ValueError(
            f"cannot resume from {folder}: it was trained on a dataset of {state['data']['dataset_size']} samples, "
            f"this one has {dataset_size}, so the data order would differ"
        )
    raw = read_weights(folder, f"{TRAIN_STATE}/{RAW_MODEL_FILE}", config, device)
    averaged = read_weights(folder, MODEL_FILE, config, device)
    parts.model.load_state_dict(raw)
    parts.ema.model.load_state_dict(averaged)
    parts.ema.load_state_dict(state["ema"])
    parts.optimizer.load_state_dict(state["optimizer"])
    parts.scheduler.load_state_dict(state["scheduler"])
    return int(state["step"]), changed


@dataclass
class Resumed:
    """Where `resume_newest` continues: the checkpoint (None: none usable, start at step 0), its step,
    the config fields that changed, and the newer checkpoints it skipped, with why."""

    folder: Path | None
    step: int
    changed: list[str]
    skipped: list[tuple[Path, str]]


def resume_newest(
    run_dir: Path, parts: TrainingState, train_config: TrainConfig, dataset_size: int, warn: Callable[[str], None]
) -> Resumed:
    """Restore the newest checkpoint of a run that is complete and intact, newest first; each one
    skipped (files missing, or a `CorruptCheckpoint`) is reported through `warn` first. A checkpoint
    of another run (changed settings, another dataset) still raises: that is not damage."""
    skipped: list[tuple[Path, str]] = []
    for _, folder in reversed(list_checkpoints(run_dir)):
        problem = checkpoint_problem(folder, training=True)
        if problem is None:
            try:
                step, changed = restore_training_state(folder, parts, train_config, dataset_size)
                return Resumed(folder, step, changed, skipped)
            except CorruptCheckpoint as e:
                problem = str(e)
        warn(f"resume: skipping {problem}")
        skipped.append((folder, problem))
    return Resumed(None, 0, [], skipped)
