"""Sampling goal images from a trained ``GoalDiffusion``: diffusers' DDIM or DPM-Solver++ with dual
classifier-free guidance, in as few denoiser evaluations as the config asks for.

The guided output is ``e = e(-, -) + s_img (e(img, -) - e(-, -)) + s_txt (e(img, txt) - e(img, -))``,
i.e. the weighted sum ``s_txt e(img, txt) + (s_img - s_txt) e(img, -) + (1 - s_img) e(-, -)``. Only
the conditionings with a non-zero weight are evaluated, all of them in one batched forward pass per
step: at guidance 1.0 / 1.0 that is a single conditional forward, at s_img = 1 two, in general three.
Guidance is the same linear combination whether the UNet predicts noise or the clean target (for a
given noisy input the two are affine in each other with weights summing to one).

The scheduler is built once per sampler and step count and only reset for each call (DPM-Solver++
keeps its previous outputs between steps); a lock keeps two threads sharing one generator from
stepping the same scheduler at once.
"""

from __future__ import annotations

import threading

import torch
from diffusers import DDIMScheduler, DPMSolverMultistepScheduler

from grmg.goalgen.config import GoalGenConfig
from grmg.goalgen.model import GoalDiffusion, conditioning, diffusion_schedule, from_target

Scheduler = DDIMScheduler | DPMSolverMultistepScheduler


def make_scheduler(config: GoalGenConfig) -> Scheduler:
    """The inference scheduler the config names, keeping the predicted clean target inside [-1, 1]
    (see GoalGenConfig.sampler); ``timestep_spacing`` None keeps each scheduler's own default."""
    common = diffusion_schedule(config)
    if config.timestep_spacing is not None:
        common["timestep_spacing"] = config.timestep_spacing
    if config.sampler == "dpm":
        return DPMSolverMultistepScheduler(**common, thresholding=True, sample_max_value=1.0)
    return DDIMScheduler(**common, clip_sample=True, clip_sample_range=1.0)


def sampler_timesteps(config: GoalGenConfig) -> torch.Tensor:
    """The training timesteps the config's sampler evaluates, in order (one-step trailing: [999])."""
    scheduler = make_scheduler(config)
    scheduler.set_timesteps(config.sample_steps)
    return scheduler.timesteps.long()


def guidance_weights(text_guidance: float, image_guidance: float) -> tuple[float, float, float]:
    """The weights of e(img, txt), e(img, -) and e(-, -) in the guided prediction (they sum to one)."""
    return text_guidance, image_guidance - text_guidance, 1.0 - image_guidance


class GoalSampler:
    """Draws goal images from one model with the sampling settings of its config."""

    def __init__(self, model: GoalDiffusion) -> None:
        self.model = model
        self.config = model.config
        self._scheduler = make_scheduler(self.config)
        self._lock = threading.Lock()

    def branches(self) -> list[tuple[str, float]]:
        """(conditioning, weight) of every conditioning the guided prediction needs, in batch order:
        "full" (image and text), "image" (image, empty prompt), "none" (neither)."""
        names = ("full", "image", "none")
        weights = guidance_weights(self.config.text_guidance, self.config.image_guidance)
        return [(n, w) for n, w in zip(names, weights, strict=True) if w != 0]

    @torch.inference_mode()
    def __call__(
        self,
        image: torch.Tensor,
        text_tokens: torch.Tensor,
        text_mask: torch.Tensor,
        null_tokens: torch.Tensor,
        null_mask: torch.Tensor,
        generator: torch.Generator | None = None,
        past: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Goal images in [-1, 1] for current images in [-1, 1] (B, 3, H, W) and their prompts' tokens;
        ``null_*`` is the encoding of the empty prompt (one row); ``past`` the earlier frames a
        ``past_offset`` model also reads (None: the current ones)."""
        branches = self.branches()
        b = image.shape[0]
        null_t, null_m = null_tokens.expand_as(text_tokens), null_mask.expand_as(text_mask)
        images = conditioning(image, past, self.config)
        inputs = {
            "full": (images, text_tokens, text_mask),
            "image": (images, null_t, null_m),
            "none": (torch.zeros_like(images), null_t, null_m),
        }
        cond, tokens, mask = (torch.cat(parts) for parts in zip(*(inputs[n] for n, _ in branches), strict=True))
        weights = [w for _, w in branches]
        x = torch.randn(image.shape, generator=generator).to(image.device)
        with self._lock:
            sched = self._scheduler
            sched.set_timesteps(self.config.sample_steps, device=image.device)
            x = x * sched.init_noise_sigma
            for t in sched.timesteps:
                inp = sched.scale_model_input(x, t).repeat(len(branches), 1, 1, 1)
                out = self.model(inp, t.expand(len(branches) * b), cond, tokens, mask).chunk(len(branches))
                guided = sum(w * e for w, e in zip(weights, out, strict=True))
                x = sched.step(guided, t, x, generator=generator).prev_sample
        return from_target(x, image, self.config)
