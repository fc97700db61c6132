"""Training the policy on the shared loop: its data stages, the text input and the loss.

Stages (docs/architecture.md, "Partial annotation"; GR-MG trains the policy in two steps, after initialising it
from video pretraining):

- ``video``: every episode with frames, ``no_action`` ones (hand and imported videos) included, as
  video samples (``PolicyDataset``): no state, no actions, so only the future-frame and progress
  terms train; its checkpoint is an ordinary policy checkpoint that the other stages ``--init`` from;
- ``pretrain``: every episode with actions, ``full`` and ``no_text``; the empty instruction of a
  ``no_text`` episode reaches the model as its learned null text token;
- ``finetune``: only the fully-annotated episodes, usually from ``--init`` (a pretrained checkpoint).
- ``locator``: the fully-annotated episodes again, training only a locator (``locator_size``,
  ``grmg/policy/locator.py``) on top of the trained policy ``--init``, whose other weights load and
  stay frozen. Nothing else depends on the locator in training (a ``keypose_input`` policy is given
  the true keypose), so a finished policy can take one; it gets its own settings
  (``LOCATOR_TRAIN``): trained inside the policy run at the trunk's pace, its keypoints never
  started to follow the block.

``fraction`` keeps the first share of each task's ``full`` episodes (the paper's 10% setting) and
leaves ``no_text`` ones alone. The goal image of every window is a real frame 1-25 steps after it
(``PolicyDataset``). Instructions are embedded in ``collate`` by the frozen MiniLM, whose cache
makes that a lookup after each phrasing's first batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import Dataset, default_collate

from grmg.checkpoint import init_weights
from grmg.datasets import PolicyDataConfig, PolicyDataset, Selection
from grmg.datasets.selection import WITH_ACTIONS
from grmg.episodes.schema import ANNOTATIONS
from grmg.policy.config import PolicyConfig
from grmg.policy.features import FeatureCache, FeatureWindows, fill_cache_parallel
from grmg.policy.generated_goals import GeneratedGoalCache, GeneratedGoalWindows, GoalMaker
from grmg.policy.inference import KIND, TASK_NAME
from grmg.policy.instructions import SentenceEncoder, default_encoder, embed_instructions
from grmg.policy.losses import policy_loss, training_forward
from grmg.policy.model import PolicyModel
from grmg.train.config import TrainConfig
from grmg.train.distributed import mean_over_ranks
from grmg.train.task import TrainTask

STAGE_ANNOTATIONS = {"video": ANNOTATIONS, "pretrain": WITH_ACTIONS, "finetune": ("full",), "locator": ("full",)}


def data_config(config: PolicyConfig, use_actions: bool = True) -> PolicyDataConfig:
    """The dataset shape a model config needs: one source for image size, h, k and the future offset.
    ``use_actions=False`` gives the video stage's samples."""
    return PolicyDataConfig(
        image_size=config.image_size,
        history=config.history,
        chunk=config.chunk,
        future_offset=config.future_offset,
        latent=config.latent,
        use_actions=use_actions,
        goal_dropout=config.goal_dropout,
        keypose_phase=config.keypose_phase,
    )


def stage_selection(stage: str, fraction: float = 1.0, variants: tuple[str, ...] | None = None) -> Selection:
    if stage not in STAGE_ANNOTATIONS:
        raise ValueError(f"unknown policy training stage {stage!r}; choose one of {sorted(STAGE_ANNOTATIONS)}")
    return Selection(annotations=STAGE_ANNOTATIONS[stage], fraction=fraction, variants=variants)


@dataclass
class PolicyTask(TrainTask):
    data: Path
    config: PolicyConfig
    stage: str = "pretrain"
    fraction: float = 1.0
    variants: tuple[str, ...] | None = None  # None: every variant in the folder
    init: Path | None = None  # checkpoint (or run folder) whose weights start the run
    cache_dir: Path | None = None  # decoded-frame cache; None decodes JPEGs on every read
    feature_dir: Path | None = None  # backbone-feature cache (configs with a backbone); None: DATA/.cache/features
    text_encoder: SentenceEncoder | None = None  # None: the frozen MiniLM on the CPU
    progress: bool = True  # bars while the backbone-feature cache is built (`--quiet` turns them off)
    feature_jobs: int = 1  # processes that fill the backbone-feature cache before training (1: in this one)
    goal_generator: GoalMaker | None = None  # makes the generated goals of config.generated_goals

    name = TASK_NAME

    def __post_init__(self) -> None:
        self.selection = stage_selection(self.stage, self.fraction, self.variants)
        if self.stage == "locator" and (not self.config.locator_size or self.init is None):
            raise ValueError("--stage locator trains a locator (--set locator_size=N) on a trained policy (--init)")
        if self.config.generated_goals and self.goal_generator is None:
            raise ValueError("generated_goals > 0 needs a goal generator to make them")

    def model_config(self) -> dict[str, Any]:
        return self.config.to_json()

    def build_model(self) -> nn.Module:
        model = PolicyModel(self.config)
        if self.stage == "locator":
            assert self.init is not None
            return with_frozen_policy(model, self.init)
        return model if self.init is None else init_weights(model, self.init, self.name, KIND)

    def dataset(self) -> Dataset:
        shape = data_config(self.config, use_actions=self.stage != "video")
        ds = PolicyDataset.from_folder(self.data, self.selection, shape, self.cache_dir)
        for path, why in ds.skipped:
            print(f"skipped {path}: {why}")
        if len(ds) == 0:
            annotations = ", ".join(self.selection.annotations)
            raise ValueError(f"{self.data}: no episodes with annotation {annotations} for stage {self.stage!r}")
        if not self.config.backbone:
            return ds
        features = self.feature_dir or Path(self.data) / ".cache" / "features"
        cache = FeatureCache(features, self.config)
        if self.feature_jobs > 1 and any(cache.missing(ep.meta, ep.length) for ep in ds.episodes):
            fill_cache_parallel(self.data, features, self.config, self.feature_jobs)  # no processes for a full cache
        windows = FeatureWindows(ds, cache, progress=self.progress)
        if not self.config.generated_goals:
            return windows
        assert self.goal_generator is not None
        generated = GeneratedGoalCache(cache, self.goal_generator)
        return GeneratedGoalWindows(windows, generated, self.config.generated_goals, progress=self.progress)

    def collate(self, samples: list[Any]) -> dict[str, Any]:
        batch = default_collate(samples)
        if self.text_encoder is None:
            self.text_encoder = default_encoder()
        batch["text"], batch["has_text"] = embed_instructions(batch["instruction"], self.text_encoder)
        return batch

    def loss(self, model: nn.Module, batch: Mapping[str, Any]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        out = training_forward(model, batch, self.config)  # type: ignore[arg-type]
        total, terms = policy_loss(out, batch, self.config, count_mean=mean_over_ranks)
        return total, {k: v.detach() for k, v in terms.items()}


def with_frozen_policy(model: PolicyModel, path: Path) -> PolicyModel:
    """The locator stage's model: every weight but the locator's from the policy at ``path`` (its own
    locator or keypose head, if any, is left out), all frozen, and a fresh locator, the only part
    that trains. Refused, naming ``--init PATH``, when the policy's weights do not fit the config."""
    init_weights(model, path, TASK_NAME, KIND, fresh="locator.")
    assert model.locator is not None
    trainable = {name for name, p in model.locator.named_parameters() if p.requires_grad}  # an ablation's stay off
    model.requires_grad_(False)
    for name, p in model.locator.named_parameters():
        p.requires_grad_(name in trainable)
    return model


# The locator stage's settings, whatever the size: a few thousand steps at a higher rate than the trunk's.
LOCATOR_TRAIN = TrainConfig(steps=3000, batch_size=64, lr=3e-3, warmup_steps=200, log_every=50, ckpt_every=500)

# The loop's settings per model size: the paper's AdamW at lr 1e-3 with warmup, cosine and clipping
# at 1.0. `cpu-vit` is about an hour on two shared cores (~19 samples/s, benchmarks/results/policy_speed.notes.md).
_TINY = TrainConfig(steps=200, batch_size=8, lr=1e-3, warmup_steps=20, log_every=10, ckpt_every=100)
TRAIN_PRESETS = {
    "tiny": _TINY,
    "tiny-lite0": _TINY,
    "cpu": TrainConfig(steps=4000, batch_size=64, lr=1e-3, warmup_steps=300, log_every=50, ckpt_every=500),
    "cpu-vit": TrainConfig(steps=2000, batch_size=32, lr=1e-3, warmup_steps=200, log_every=25, ckpt_every=250),
    "gpu": TrainConfig(steps=50_000, batch_size=128, lr=1e-3, warmup_steps=2000, ckpt_every=2500, num_workers=8),
}
