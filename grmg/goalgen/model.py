"""The progress-guided goal image diffusion model (InstructPix2Pix-style, in pixel space).

The UNet sees the noisy goal image concatenated channel-wise with the current static image (and,
with ``past_offset``, an earlier one) and cross-attends to the prompt's token embeddings. Training
is DDPM with InstructPix2Pix's classifier-free dropout (text only, image only, both), which is what lets sampling
(grmg.goalgen.sampling) guide by text and image separately. What is diffused (the goal or its change
from the current frame) and what the UNet predicts (noise or the clean target) are config choices
(GoalGenConfig.target / prediction).
"""

from __future__ import annotations

import torch
from diffusers import DDPMScheduler, UNet2DConditionModel
from torch import nn
from torch.nn import functional as F

from grmg.goalgen.config import GoalGenConfig


def to_unit(images: torch.Tensor) -> torch.Tensor:
    """uint8 (B, 3, H, W) -> float in [-1, 1], the range the diffusion model works in."""
    return images.float() / 127.5 - 1.0


def to_uint8(images: torch.Tensor) -> torch.Tensor:
    return ((images.clamp(-1, 1) + 1.0) * 127.5).round().to(torch.uint8)


class GoalDiffusion(nn.Module):
    def __init__(self, config: GoalGenConfig) -> None:
        super().__init__()
        self.config = config
        levels = range(len(config.block_out_channels))
        attn = set(config.attention_levels)
        self.unet = UNet2DConditionModel(
            sample_size=config.image_size,
            in_channels=6 + (3 if config.past_offset else 0),  # noisy goal + current image (+ past image)
            out_channels=3,
            layers_per_block=config.layers_per_block,
            block_out_channels=config.block_out_channels,
            down_block_types=tuple("CrossAttnDownBlock2D" if i in attn else "DownBlock2D" for i in levels),
            up_block_types=tuple("CrossAttnUpBlock2D" if i in attn else "UpBlock2D" for i in reversed(levels)),
            cross_attention_dim=config.text_dim,
            attention_head_dim=config.attention_head_dim,
            norm_num_groups=config.norm_num_groups,
        )

    def forward(
        self,
        noisy: torch.Tensor,
        timesteps: torch.Tensor,
        cond_image: torch.Tensor,
        text_tokens: torch.Tensor,
        text_mask: torch.Tensor,
    ) -> torch.Tensor:
        """The prediction for ``noisy`` goals given the conditioning images (``conditioning``) and the
        prompt tokens."""
        x = torch.cat([noisy, cond_image], dim=1)
        return self.unet(x, timesteps, encoder_hidden_states=text_tokens, encoder_attention_mask=text_mask).sample


def conditioning(image: torch.Tensor, past: torch.Tensor | None, config: GoalGenConfig) -> torch.Tensor:
    """The images the UNet is conditioned on: the current one, and for a ``past_offset`` model the
    earlier one too (None: the current one again, a scene standing still)."""
    if not config.past_offset:
        return image
    return torch.cat([image, image if past is None else past], dim=1)


def widen_input(weights: dict[str, torch.Tensor], model: nn.Module) -> dict[str, torch.Tensor]:
    """A current-frame checkpoint's weights for a ``past_offset`` model (``--init``): the input
    convolution's weights for the past frame start at zero, so the new model begins as exactly the
    old one and learns from there what the motion adds."""
    key = "unet.conv_in.weight"
    have, want = weights.get(key), model.state_dict()[key]
    if have is None or have.shape[1] >= want.shape[1]:
        return weights
    extra = have.new_zeros(have.shape[0], want.shape[1] - have.shape[1], *have.shape[2:])
    return {**weights, key: torch.cat([have, extra], dim=1)}


def to_target(goal: torch.Tensor, image: torch.Tensor, config: GoalGenConfig) -> torch.Tensor:
    """The diffused quantity in [-1, 1]: the goal, or half its difference from the current image."""
    return (goal - image) / 2 if config.target == "change" else goal


def from_target(x: torch.Tensor, image: torch.Tensor, config: GoalGenConfig) -> torch.Tensor:
    """Inverse of ``to_target``: a goal image in [-1, 1]."""
    return (image + 2 * x if config.target == "change" else x).clamp(-1, 1)


def diffusion_schedule(config: GoalGenConfig) -> dict:
    """The noise schedule that training and every inference scheduler share."""
    return {
        "num_train_timesteps": config.train_timesteps,
        "beta_schedule": config.beta_schedule,
        "prediction_type": config.prediction,
    }


def noise_scheduler(config: GoalGenConfig) -> DDPMScheduler:
    return DDPMScheduler(**diffusion_schedule(config))


def dropout_masks(batch: int, config: GoalGenConfig, generator: torch.Generator | None) -> tuple[torch.Tensor, ...]:
    """(drop_text, drop_image) booleans per sample: text only, image only and both, disjointly."""
    r = torch.rand(batch, generator=generator)
    t_only = r < config.drop_text
    i_only = (r >= config.drop_text) & (r < config.drop_text + config.drop_image)
    both = (r >= config.drop_text + config.drop_image) & (r < config.drop_text + config.drop_image + config.drop_both)
    return t_only | both, i_only | both


def diffusion_loss(
    model: nn.Module,
    config: GoalGenConfig,
    scheduler: DDPMScheduler,
    image: torch.Tensor,
    goal: torch.Tensor,
    text_tokens: torch.Tensor,
    text_mask: torch.Tensor,
    null_tokens: torch.Tensor,
    null_mask: torch.Tensor,
    generator: torch.Generator | None = None,
    sampler_timesteps: torch.Tensor | None = None,
    past: torch.Tensor | None = None,
) -> torch.Tensor:
    """The MSE of the configured prediction (noise or clean target) on a batch. ``image`` and ``goal``
    are in [-1, 1]; ``null_*`` is the
    encoding of the empty prompt, which replaces the text of the text-dropped samples. ``model`` may be
    a DistributedDataParallel wrapper, hence the separate ``config``; it is called exactly once.
    ``sampler_timesteps`` (those the configured sampler evaluates) receive a share
    ``config.sampler_timestep_share`` of the samples; the others draw their timestep uniformly. ``past``
    is the earlier frame a ``past_offset`` model is also conditioned on (dropped with the image)."""
    b, device = goal.shape[0], goal.device
    drop_text, drop_image = (m.to(device) for m in dropout_masks(b, config, generator))
    tokens = torch.where(drop_text[:, None, None], null_tokens.expand_as(text_tokens), text_tokens)
    mask = torch.where(drop_text[:, None], null_mask.expand_as(text_mask), text_mask)
    cond = conditioning(image, past, config) * (~drop_image)[:, None, None, None]
    target = to_target(goal, image, config)
    noise = torch.randn(goal.shape, generator=generator).to(device)
    t = torch.randint(0, scheduler.config.num_train_timesteps, (b,), generator=generator)
    if sampler_timesteps is not None and config.sampler_timestep_share > 0:
        at_sampler = torch.rand(b, generator=generator) < config.sampler_timestep_share
        pick = sampler_timesteps.cpu()[torch.randint(0, len(sampler_timesteps), (b,), generator=generator)]
        t = torch.where(at_sampler, pick, t)
    t = t.to(device)
    noisy = scheduler.add_noise(target, noise, t)
    return F.mse_loss(model(noisy, t, cond, tokens, mask), noise if config.prediction == "epsilon" else target)
