"""Read-out heads on the query tokens: progress from [PROG], future frames from [OBS], and (when
``w_keypose`` > 0) the next keypose from [ACT].

Progress is a sigmoid regression of (t+1)/N: the closed loop feeds it back into the goal generator's
prompt (docs/architecture.md, "Goal generator"). The future-image head is GR-1's auxiliary task:
from the step's [OBS] tokens, a small MAE-style decoder paints frame t + future_offset of both
cameras, one patch per learned mask token. Its target is each patch normalised to zero mean and unit
variance (MAE's normalised-pixel loss), so the loss rewards structure (edges, where the gripper will
be) rather than the flat table colour that dominates raw pixels.

The keypose head regresses where the EE will be when the gripper command next changes
(``grmg.datasets.policy_dataset.next_keyposes``), as an offset from the current EE position. The
action chunk covers the next few centimetres; this target is tens of centimetres away and differs
between resets by exactly where the instructed block lies, so reading it from [ACT], the token the
action head also reads, makes that token localise the block rather than carry an average reach.
"""

from __future__ import annotations

import torch
from torch import nn

from grmg.policy.config import PolicyConfig
from grmg.policy.image_encoder import CAMERA_IDS
from grmg.policy.layers import Stack


def _mlp(d_model: int, out: int) -> nn.Sequential:
    """The read-out shape of the small heads: one hidden layer as wide as the trunk."""
    return nn.Sequential(nn.Linear(d_model, d_model), nn.GELU(), nn.Linear(d_model, out))


class ProgressHead(nn.Module):
    def __init__(self, d_model: int) -> None:
        super().__init__()
        self.mlp = _mlp(d_model, 1)

    def forward(self, feature: torch.Tensor) -> torch.Tensor:
        """(..., d_model) -> (...) progress in (0, 1)."""
        return torch.sigmoid(self.mlp(feature).squeeze(-1))


class KeyposeHead(nn.Module):
    def __init__(self, d_model: int) -> None:
        super().__init__()
        self.mlp = _mlp(d_model, 3)

    def forward(self, feature: torch.Tensor) -> torch.Tensor:
        """(..., d_model) -> (..., 3) the keypose's world-frame offset from the EE, over keypose_scale."""
        return self.mlp(feature)


def patchify(images: torch.Tensor, patch: int) -> torch.Tensor:
    """(..., 3, S, S) -> (..., (S/patch)^2, patch*patch*3), patches in row-major order."""
    *lead, c, s, _ = images.shape
    g = s // patch
    x = images.reshape(*lead, c, g, patch, g, patch)
    x = x.movedim(-5, -1)  # (..., g, patch, g, patch, c)
    x = x.transpose(-4, -3)  # (..., g, g, patch, patch, c)
    return x.reshape(*lead, g * g, patch * patch * c)


def normalised_patches(images: torch.Tensor, patch: int, eps: float = 1e-6) -> torch.Tensor:
    """uint8 (..., 3, S, S) -> per-patch standardised pixel targets (..., P, patch*patch*3)."""
    x = patchify(images.float() / 255.0, patch)
    mean, var = x.mean(-1, keepdim=True), x.var(-1, keepdim=True, unbiased=False)
    return (x - mean) / (var + eps).sqrt()


class FutureDecoder(nn.Module):
    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        d, patches = config.dec_dim, (config.image_size // config.dec_patch) ** 2
        self.obs_in = nn.Linear(config.d_model, d)
        self.obs_pos = nn.Parameter(torch.randn(1, config.obs_tokens, d) * 0.02)
        self.mask_pos = nn.Parameter(torch.randn(1, patches, d) * 0.02)  # mask token = its position
        self.camera = nn.Parameter(torch.randn(len(CAMERA_IDS), 1, d) * 0.02)
        self.stack = Stack(config.dec_layers, d, config.aux_heads, config.mlp_ratio, config.dropout)
        self.out = nn.Linear(d, config.dec_patch**2 * 3)

    def forward(self, obs: torch.Tensor) -> dict[str, torch.Tensor]:
        """obs (N, n_obs, d_model) -> {camera: (N, P, patch*patch*3) predicted normalised patches}."""
        n, n_obs = obs.shape[:2]
        ctx = self.obs_in(obs) + self.obs_pos
        masks = self.mask_pos + self.camera  # (cameras, P, d): both cameras decoded in one batch
        x = torch.cat([ctx.unsqueeze(0).expand(len(CAMERA_IDS), -1, -1, -1), masks[:, None].expand(-1, n, -1, -1)], 2)
        y = self.out(self.stack(x.flatten(0, 1))[:, n_obs:]).unflatten(0, (len(CAMERA_IDS), n))
        return {cam: y[i] for cam, i in CAMERA_IDS.items()}
