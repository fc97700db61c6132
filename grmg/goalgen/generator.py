"""The goal generator's public call: ``generate(image, instruction, progress) -> goal image``.

It owns what inference needs besides the weights: prompt construction with the progress sentence
(or without it, for the ablation), the frozen text encoder, resizing to the model's resolution,
and the sampler settings. Batched: one call generates goals for many (image, instruction, progress)
triples in one pass of the sampler. Built for a closed loop on one CPU thread: inference mode, the
UNet in channels-last layout (about 10% faster on CPU), the empty prompt's encoding kept on the
device, the scheduler built once (grmg.goalgen.sampling).
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from grmg.checkpoint import load_model_checkpoint
from grmg.goalgen.config import GoalGenConfig
from grmg.goalgen.model import GoalDiffusion, to_uint8, to_unit
from grmg.goalgen.sampling import GoalSampler
from grmg.images import resize_square
from grmg.progress import bin_of_progress, progress_prompt
from grmg.text import get_text_encoder

TASK_NAME = "goalgen"  # the checkpoint's "task" field
INFERENCE_FIELDS = frozenset({"sampler", "sample_steps", "timestep_spacing", "text_guidance", "image_guidance"})


class GoalGenerator:
    @classmethod
    def from_checkpoint(
        cls, path: str | Path, device: str | torch.device | None = None, **sampling: object
    ) -> GoalGenerator:
        """A checkpoint folder, or a run folder (its newest checkpoint); EMA weights, never pickle.
        ``sampling`` overrides the inference settings saved with the model (INFERENCE_FIELDS), e.g.
        for a faster closed loop."""
        unknown = sorted(set(sampling) - INFERENCE_FIELDS)
        if unknown:
            raise ValueError(f"only {sorted(INFERENCE_FIELDS)} can be overridden at load time; got {unknown}")
        config, state = load_model_checkpoint(path, TASK_NAME, "a goal generator")
        model = GoalDiffusion(replace(GoalGenConfig.from_json(config["model"]), **sampling))
        model.load_state_dict(state)
        return cls(model.to(memory_format=torch.channels_last), device)

    def __init__(self, model: GoalDiffusion, device: str | torch.device | None = None) -> None:
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.model = model.to(self.device).eval()
        self.config = model.config
        self.text = get_text_encoder(self.device)
        null = self.text.encode([""])
        self._null = null.tokens.to(self.device), null.mask.to(self.device)
        self._sample = GoalSampler(self.model)

    @functools.cached_property
    def fingerprint(self) -> str:
        """12 hex digits naming the weights and the sampling settings: what a cache of this
        generator's goals is keyed by (grmg/policy/generated_goals.py)."""
        digest = hashlib.sha1(json.dumps(self.config.to_json(), sort_keys=True).encode())
        for name, tensor in sorted(self.model.state_dict().items()):
            digest.update(name.encode())
            digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
        return digest.hexdigest()[:12]

    def prompts(self, instructions: Sequence[str], progress: Sequence[float]) -> list[str]:
        """Progress in [0, 1] is floored to its bin (grmg/progress.py); ignored by a no-progress model."""
        if self.config.use_progress:
            return [progress_prompt(i, bin_of_progress(p)) for i, p in zip(instructions, progress, strict=True)]
        return [progress_prompt(i, None) for i in instructions]

    def generate(
        self,
        image: np.ndarray,
        instruction: str | Sequence[str],
        progress: float | Sequence[float] = 0.0,
        seed: int | None = None,
        past: np.ndarray | None = None,
    ) -> np.ndarray:
        """RGB uint8 (H, W, 3) or (B, H, W, 3) square images -> goal images of the same layout at the
        model's resolution. A single instruction/progress applies to the whole batch. ``past``: the
        frames ``config.past_offset`` steps earlier, in the same layout, which a model with a
        ``past_offset`` reads (None: the current ones, a still scene); other models ignore it."""
        single = image.ndim == 3
        images = _as_batch("image", image)
        past_images = None if past is None or not self.config.past_offset else _as_batch("past", past)
        if past_images is not None and past_images.shape != images.shape:
            raise ValueError(f"past must have the images' shape {image.shape}; got {past.shape}")
        b = len(images)
        instructions = [instruction] * b if isinstance(instruction, str) else list(instruction)
        prog = [float(progress)] * b if isinstance(progress, int | float) else [float(p) for p in progress]
        if len(instructions) != b or len(prog) != b:
            raise ValueError(f"{b} images need {b} instructions and progress values")
        x, earlier = self._unit(images), None if past_images is None else self._unit(past_images)
        text = self.text.encode(self.prompts(instructions, prog))
        gen = torch.Generator().manual_seed(seed) if seed is not None else None
        tokens, mask = text.tokens.to(self.device), text.mask.to(self.device)
        out = self._sample(x, tokens, mask, *self._null, generator=gen, past=earlier)
        goals = to_uint8(out).permute(0, 2, 3, 1).cpu().numpy()
        return goals[0] if single else goals

    def generate_for_samples(self, samples: Sequence[dict], seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(current, generated, true goal) images (B, H, W, 3) for ``GoalGenDataset`` samples: each
        sample's frame, instruction, progress at mid-bin (which floors back to the same bin) and, where
        the samples carry one, past frame."""
        current, truth = (np.stack([s[k].transpose(1, 2, 0) for s in samples]) for k in ("image", "goal"))
        past = np.stack([s["past"].transpose(1, 2, 0) for s in samples]) if "past" in samples[0] else None
        progress = [(s["progress_bin"] + 0.5) / 10 for s in samples]
        goals = self.generate(current, [s["instruction"] for s in samples], progress, seed=seed, past=past)
        return current, goals, truth

    def _unit(self, images: np.ndarray) -> torch.Tensor:
        """(B, H, W, 3) uint8 -> (B, 3, S, S) in [-1, 1] at the model's resolution, on its device."""
        small = np.stack([resize_square(im, self.config.image_size) for im in images])
        return to_unit(torch.from_numpy(small).permute(0, 3, 1, 2)).to(self.device)


def _as_batch(name: str, image: np.ndarray) -> np.ndarray:
    images = image[None] if image.ndim == 3 else image
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8 (H, W, 3) or (B, H, W, 3); got {image.shape} {image.dtype}")
    return images
