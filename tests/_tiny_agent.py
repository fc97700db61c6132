"""Tiny GR-MG checkpoints trained from real scripted episodes, shared by the agent and rollout tests.

Two optimiser steps each: the weights are barely trained, which is all the closed loop needs to be
exercised end to end (the predicted progress is already far from 0, so feeding it back is visible).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import rerun.chunk
import torch

from grmg.generation import GenerateConfig, generate
from grmg.goalgen import get_config as goalgen_config
from grmg.goalgen.train_task import GoalGenTask
from grmg.policy import get_config as policy_config
from grmg.policy.train_task import PolicyTask
from grmg.train import TrainConfig, Trainer

TASKS = ("open_drawer", "close_drawer")
IMAGE_SIZE = 32  # recorded and rendered; the tiny models resize to 16


@dataclass(frozen=True)
class TinyModels:
    data: Path
    policy: Path
    goalgen: Path


def train_tiny(root: Path, policy_overrides: dict | None = None, goalgen_overrides: dict | None = None,
               data: Path | None = None) -> TinyModels:  # fmt: skip
    torch.set_num_threads(1)  # the agent's default per process; tiny models are faster on one thread
    if data is None:
        data = root / "data"
        generate(GenerateConfig(data, episodes=2, tasks=TASKS, image_size=IMAGE_SIZE))
    train = TrainConfig(steps=2, batch_size=4, lr=1e-3, warmup_steps=1, log_every=1, ckpt_every=2)
    gg = goalgen_config("tiny", **(goalgen_overrides or {}))
    Trainer(GoalGenTask(data, gg), train, root / "goalgen", progress=False).fit()
    pc = policy_config("tiny").with_(**(policy_overrides or {}))
    Trainer(PolicyTask(data, pc), train, root / "policy", progress=False).fit()
    return TinyModels(data, root / "policy", root / "goalgen")


def rrd_rows(path: Path, entity: str, column: str, recording: int = 0) -> list[tuple[int, object]]:
    """(step, value) of every temporal row of one entity's column in one recording of an .rrd file."""
    reader = rerun.chunk.RrdReader(path)
    store = reader.recordings()[recording]
    rows = []
    for chunk in reader.stream(store=store).to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if column in batch.schema.names:
            rows += zip(batch.column("step").to_pylist(), batch.column(column).to_pylist(), strict=True)
    return sorted(rows, key=lambda r: r[0])


def rrd_entities(path: Path, recording: int = 0) -> set[str]:
    reader = rerun.chunk.RrdReader(path)
    return {c.entity_path for c in reader.stream(store=reader.recordings()[recording]).to_chunks()}
