"""The policy's training loss (docs/architecture.md, "Policy"): SmoothL1 or L1(arm) + 0.01 BCE(gripper) + 1.0 KL
+ 0.1 future(static) + 0.1 future(wrist) + 1.0 progress, weights from the config, and w_keypose
SmoothL1(next keypose) for a config with a keypose head, or for a ``cells`` locator the negative
log-likelihood of the next keypose under its mixture (sigma ``keypose_scale``).

Every term is a mean over the entries its mask keeps (the dataset's ``action_mask`` for the chunk and,
through its first entry, the KL; ``future_static_mask`` and ``future_wrist_mask`` for each camera's
frames, the wrist's off for an imported video, whose wrist channel is black; ``progress_mask`` for
progress), so padding past an episode's end never teaches anything and a batch's loss does not
depend on how much of it is padding. A term whose mask is empty in a batch contributes zero: the
video stage's samples (no actions) switch the three action terms off that way.

Under DDP each rank holds part of the global batch and DDP averages the ranks' gradients, so a
per-rank mean would weight a rank's entries by 1 / (its own count). ``count_mean`` (the trainer's
``mean_over_ranks``) replaces each count by the ranks' mean count, which makes the averaged gradient
the gradient of the global batch's masked mean: the same loss one process computes on that batch.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
import torch.nn.functional as F

from grmg.policy.config import PolicyConfig
from grmg.policy.cvae import kl_to_standard_normal
from grmg.policy.heads import normalised_patches
from grmg.policy.locator import Located
from grmg.policy.model import PolicyModel, PolicyOutput
from grmg.policy.state import keypose_target, normalise_arm
from grmg.sim.cameras import CAMERAS


def masked_mean(values: torch.Tensor, mask: torch.Tensor, count: torch.Tensor | None = None) -> torch.Tensor:
    """Mean of ``values`` over the entries where ``mask`` (broadcast to its shape) is True; 0 if none.
    ``count`` replaces the number of kept entries as the divisor (see the module docstring)."""
    mask = mask.to(values.dtype).expand_as(values)
    count = mask.sum() if count is None else count
    return (values * mask).sum() / torch.where(count > 0, count, torch.ones_like(count))


def mixture_nll(located: Located, target: torch.Tensor) -> torch.Tensor:
    """(B, T) the negative log-likelihood (up to a constant) of the (B, T, 3) keypose targets under a
    ``cells`` locator's mixture: a unit Gaussian per cell in the keypose head's units."""
    assert located.log_weights is not None and located.means is not None
    fit = -0.5 * (located.means - target[:, :, None]).square().sum(-1)
    return -torch.logsumexp(located.log_weights + fit, -1)


def masked_terms(
    out: PolicyOutput, batch: Mapping[str, torch.Tensor], config: PolicyConfig
) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """{term: (per-entry values, mask)}: what ``policy_loss`` averages, for callers that pool the
    entries of many batches (a held-out evaluation) instead of averaging per batch."""
    if out.mu is None or out.logvar is None or out.future is None:
        raise ValueError("policy_loss needs the posterior and future frames: pass actions and decode_future")
    actions, action_mask = batch["actions"], batch["action_mask"]
    arm_loss = F.l1_loss if config.arm_loss == "l1" else F.smooth_l1_loss
    arm = arm_loss(out.arm, normalise_arm(actions, config), reduction="none")
    grip = F.binary_cross_entropy_with_logits(out.gripper_logit, actions[..., 6], reduction="none")
    masked = {  # a step's first chunk entry is its own action: present iff the step has actions
        "arm": (arm, action_mask[..., None]),
        "gripper": (grip, action_mask),
        "kl": (kl_to_standard_normal(out.mu, out.logvar), action_mask[..., 0]),
        "progress": ((out.progress - batch["progress"]).square(), batch["progress_mask"]),
    }
    if out.keypose is not None:
        target = keypose_target(batch["keypose"], batch["states"], config)
        if out.located is not None and out.located.means is not None:
            keypose = mixture_nll(out.located, target)
        else:
            keypose = F.smooth_l1_loss(out.keypose, target, reduction="none").mean(-1)
        masked["keypose"] = (keypose, action_mask[..., 0])
    for cam in CAMERAS:
        target = normalised_patches(batch[f"future_{cam}"], config.dec_patch)
        masked[f"future_{cam}"] = ((out.future[cam] - target).square().mean((-1, -2)), batch[f"future_{cam}_mask"])
    return masked


def policy_loss(
    out: PolicyOutput,
    batch: Mapping[str, torch.Tensor],
    config: PolicyConfig,
    count_mean: Callable[[torch.Tensor], torch.Tensor] | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """(total, {term: unweighted value}) for a batch of dataset samples and the model's output on it."""
    masked = masked_terms(out, batch, config)
    counts = torch.stack([m.expand_as(v).sum().float() for v, m in masked.values()])
    if count_mean is not None:
        counts = count_mean(counts)
    terms = {name: masked_mean(v, m, c) for (name, (v, m)), c in zip(masked.items(), counts, strict=True)}
    weights = {
        "arm": config.w_arm,
        "gripper": config.w_gripper,
        "kl": config.w_kl,
        "progress": config.w_progress,
        "future_static": config.w_future_static,
        "future_wrist": config.w_future_wrist,
        "keypose": config.w_keypose,
    }
    total = sum(weights[k] * v for k, v in terms.items())
    assert isinstance(total, torch.Tensor)
    return total, terms


def training_forward(model: PolicyModel, batch: Mapping[str, torch.Tensor], config: PolicyConfig) -> PolicyOutput:
    """The model on a collated training batch (dataset keys plus ``text``/``has_text``), with the true
    chunks for the cVAE encoder, each sample's own posterior noise when the batch carries it, and the
    future frames decoded, and for a ``keypose_input`` config the true next keypose jittered by the
    sample's own draw. ``model`` may be a DDP wrapper (hence ``config``, the model's own)."""
    keypose = None
    if config.keypose_input:
        keypose = batch["keypose"] + config.keypose_noise * batch["keypose_jitter"][:, None]
    return model(
        batch["static"],
        batch["wrist"],
        batch["states"],
        batch["goal"],
        batch["text"],
        batch["has_text"],
        actions=batch["actions"],
        action_mask=batch["action_mask"],
        latent_noise=batch.get("latent_noise"),
        decode_future=True,
        keypose=keypose,
        locate=batch.get("locate"),
        command=batch["command"],
        locate_shift=batch.get("locate_shift"),
    )
