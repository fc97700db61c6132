"""The policy's training loss (DESIGN.md): SmoothL1(arm) + 0.01 BCE(gripper) + 1.0 KL
+ 0.1 future(static) + 0.1 future(wrist) + 1.0 progress, weights from the config.

Every term is a mean over the entries its mask keeps (the dataset's ``action_mask`` for the chunk,
``step_mask`` for the KL, ``future_mask`` for the frames, ``progress_mask`` for progress), so
padding past an episode's end never teaches anything and a batch's loss does not depend on how much
of it is padding. A term whose mask is empty in a batch contributes zero.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
import torch.nn.functional as F

from grmg.policy.config import PolicyConfig
from grmg.policy.cvae import kl_to_standard_normal
from grmg.policy.heads import normalised_patches
from grmg.policy.model import PolicyModel, PolicyOutput
from grmg.policy.state import normalise_arm


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` over the entries where ``mask`` (broadcast to its shape) is True; 0 if none."""
    mask = mask.to(values.dtype).expand_as(values)
    return (values * mask).sum() / mask.sum().clamp(min=1.0)


def policy_loss(
    out: PolicyOutput, batch: Mapping[str, torch.Tensor], config: PolicyConfig
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """(total, {term: unweighted value}) for a batch of dataset samples and the model's output on it."""
    if out.mu is None or out.logvar is None or out.future is None:
        raise ValueError("policy_loss needs the posterior and future frames: pass actions and decode_future")
    actions, action_mask = batch["actions"], batch["action_mask"]
    arm = F.smooth_l1_loss(out.arm, normalise_arm(actions, config), reduction="none")
    grip = F.binary_cross_entropy_with_logits(out.gripper_logit, actions[..., 6], reduction="none")
    terms = {
        "arm": masked_mean(arm, action_mask[..., None]),
        "gripper": masked_mean(grip, action_mask),
        "kl": masked_mean(kl_to_standard_normal(out.mu, out.logvar), batch["step_mask"]),
        "progress": masked_mean((out.progress - batch["progress"]).square(), batch["progress_mask"]),
    }
    for cam in ("static", "wrist"):
        target = normalised_patches(batch[f"future_{cam}"], config.dec_patch)
        error = (out.future[cam] - target).square().mean((-1, -2))
        terms[f"future_{cam}"] = masked_mean(error, batch["future_mask"])
    weights = {
        "arm": config.w_arm,
        "gripper": config.w_gripper,
        "kl": config.w_kl,
        "progress": config.w_progress,
        "future_static": config.w_future_static,
        "future_wrist": config.w_future_wrist,
    }
    total = sum(weights[k] * v for k, v in terms.items())
    assert isinstance(total, torch.Tensor)
    return total, terms


def training_forward(model: PolicyModel, batch: Mapping[str, torch.Tensor]) -> PolicyOutput:
    """The model on a collated training batch (dataset keys plus ``text``/``has_text``), with the true
    chunks for the cVAE encoder and the future frames decoded. ``model`` may be a DDP wrapper."""
    return model(
        batch["static"],
        batch["wrist"],
        batch["states"],
        batch["goal"],
        batch["text"],
        batch["has_text"],
        actions=batch["actions"],
        action_mask=batch["action_mask"],
        decode_future=True,
    )
