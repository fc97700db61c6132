"""Training the goal generator on the shared loop (grmg.train): data, loss, held-out sample grids.

The dataset is every episode with text on the ``train`` side of the id-hash split; the held-out
side supplies the periodic grid (current | generated | true goal, one row per sample) that is saved
as PNG and logged to a Rerun recording in the run folder, so a user sees during training whether the
goals are becoming plausible, not just whether the loss falls.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from grmg.checkpoint import init_weights
from grmg.datasets import GoalGenDataConfig, GoalGenDataset, Selection
from grmg.goalgen.config import GoalGenConfig
from grmg.goalgen.generator import TASK_NAME, GoalGenerator
from grmg.goalgen.model import GoalDiffusion, diffusion_loss, noise_scheduler, to_unit, widen_input
from grmg.goalgen.sampling import sampler_timesteps
from grmg.images import enlarge_for_viewing
from grmg.progress import progress_prompt
from grmg.text import get_text_encoder
from grmg.train.config import TrainConfig
from grmg.train.task import TrainTask

GRID_ROWS = 8
GRID_MIN_TILE = 128  # pixels: sample grids of small models are enlarged to this for viewing


class GoalGenTask(TrainTask):
    name = TASK_NAME

    def __init__(
        self,
        data: str | Path,
        config: GoalGenConfig,
        selection: Selection | None = None,
        cache_dir: str | Path | None = None,
        seed: int = 0,
        progress: bool = True,
        init: str | Path | None = None,
    ) -> None:
        """``progress``: a bar while the episodes load (`--quiet` turns it off); ``init``: a goal generator
        checkpoint (or run) whose weights start the run, e.g. to train the shipped one further."""
        self.data = Path(data)
        self.progress = progress
        self.config = config
        self.selection = selection or Selection()
        self.cache_dir = cache_dir
        self.data_config = GoalGenDataConfig(config.image_size, config.goal_offset, seed, config.past_offset)
        self.scheduler = noise_scheduler(config)
        self.sampler_timesteps = sampler_timesteps(config) if config.sampler_timestep_share else None
        self.init = init
        self._rerun = None
        self._grid_samples: list[dict] | None = None

    def model_config(self) -> dict:
        return self.config.to_json()

    def build_model(self) -> nn.Module:
        model = GoalDiffusion(self.config)
        if self.init is None:
            return model
        return init_weights(model, self.init, self.name, "a goal generator", adapt=widen_input)

    def _dataset(self, split: str) -> GoalGenDataset:
        selection = replace(self.selection, split=split)
        return GoalGenDataset.from_folder(self.data, selection, self.data_config, self.cache_dir, self.progress)

    def dataset(self) -> GoalGenDataset:
        ds = self._dataset("train")
        if len(ds) == 0:
            # A handful of episodes can all hash to the held-out side: train on them rather than fail.
            ds = self._dataset("all")
            if len(ds):
                print(f"all {len(ds.episodes)} episodes with text fell on the held-out side; training on all of them")
        for path, reason in ds.skipped:
            print(f"skipping unreadable episode {path}: {reason}")
        if len(ds) == 0:
            raise ValueError(f"{self.data}: no episodes with text to train the goal generator on ({self.selection})")
        return ds

    def prompts(self, instructions: list[str], bins: torch.Tensor) -> list[str]:
        if not self.config.use_progress:
            return [progress_prompt(i, None) for i in instructions]
        return [progress_prompt(i, int(b)) for i, b in zip(instructions, bins.tolist(), strict=True)]

    def loss(self, model: nn.Module, batch: dict) -> tuple[torch.Tensor, dict]:
        device = batch["goal"].device
        text = get_text_encoder(device)
        emb, null = text.encode(self.prompts(batch["instruction"], batch["progress_bin"])), text.encode([""])
        loss = diffusion_loss(
            model,
            self.config,
            self.scheduler,
            to_unit(batch["image"]),
            to_unit(batch["goal"]),
            emb.tokens.to(device),
            emb.mask.to(device),
            null.tokens.to(device),
            null.mask.to(device),
            sampler_timesteps=self.sampler_timesteps,
            past=to_unit(batch["past"]) if "past" in batch else None,
        )
        return loss, {}

    def sample(self, ema_model: nn.Module, step: int, out_dir: Path) -> None:
        """A grid of held-out (current, generated, true goal) rows, PNG + Rerun, fixed samples and seed."""
        samples = self._grid_samples = self._grid_samples or self._pick_grid_samples()
        generator = GoalGenerator(ema_model, device=next(ema_model.parameters()).device)
        current, generated, truth = generator.generate_for_samples(samples, seed=0)
        rows = [np.concatenate(row, axis=1) for row in zip(current, generated, truth, strict=True)]
        grid = enlarge_for_viewing(np.concatenate(rows, axis=0), current.shape[1], GRID_MIN_TILE)
        out_dir.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out_dir / f"step_{step:08d}.png"), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
        self._log_rerun(out_dir, step, grid, samples)

    def _pick_grid_samples(self) -> list[dict]:
        held = self._dataset("heldout")
        if len(held) == 0:
            held = self._dataset("train")  # tiny folders: show training samples rather than nothing
        picks = np.linspace(0, len(held) - 1, min(GRID_ROWS, len(held))).round().astype(int)
        return [held[int(i)] for i in picks]

    def _log_rerun(self, out_dir: Path, step: int, grid: np.ndarray, samples: list[dict]) -> None:
        import rerun as rr

        if self._rerun is None:  # one recording per process; a resumed run starts a new file
            self._rerun = rr.RecordingStream("grmg_goalgen_training")
            self._rerun.save(out_dir / f"samples_from_step_{step:08d}.rrd")
        rec = self._rerun
        rec.set_time("step", sequence=step)
        rec.log("held_out/grid", rr.Image(grid))
        text = "\n".join(f"{i}: {s['instruction']} (bin {s['progress_bin']})" for i, s in enumerate(samples))
        rec.log("held_out/prompts", rr.TextDocument(text))
        rec.flush()


# Training settings that go with each model size (any of them can be overridden on the command line).
TRAIN_PRESETS: dict[str, TrainConfig] = {
    "tiny": TrainConfig(steps=40, batch_size=8, lr=1e-3, warmup_steps=5, log_every=10, ckpt_every=20),
    "cpu": TrainConfig(
        steps=1500, batch_size=16, lr=3e-4, warmup_steps=100, log_every=25, ckpt_every=250, sample_every=250
    ),
    "gpu": TrainConfig(
        steps=30000, batch_size=64, lr=1e-4, warmup_steps=500, log_every=100, ckpt_every=2000, sample_every=2000
    ),
}
