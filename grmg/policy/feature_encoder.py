"""Frozen backbone features -> a few instruction-aware tokens per image.

The frozen EfficientNet (``grmg.policy.backbone``) turns each camera image into a grid of cells
(with the stride-16 cut, 112 channels, 4x4 at 64 px; with the stride-8 cut, 40 channels, 8x8). This
module is what the policy learns on top of them. Every cell is projected to ``enc_dim`` and given
its position and its image's role (static, wrist, goal); with ``film`` the instruction's sentence
embedding scales and shifts every cell (FiLM) and is added to the resampler's learned queries, so
"lift the red block" and "lift the blue block" read different cells of the same image; the
``enc_layers`` self-attention blocks mix the cells and the perceiver resampler reduces them to
``resampler_tokens`` tokens for the trunk. Without ``film`` (and in the no-text ablation) the text
input is never read here, so the ablation stays an ablation.

Attention pooling keeps *what* is in an image better than *where*: with oracle goals the shipped
policy closed the gripper where the target block's x did not move it at all. ``keypoints`` adds a
spatial softmax (Levine et al.'s keypoints, robomimic's default for manipulation): each of K maps
over the mixed, instruction-conditioned cells gives its expected image coordinates, and those 2K
numbers, embedded, are added to every token of the image, so a position arrives as a number the
trunk can subtract from the gripper's.
"""

from __future__ import annotations

import torch
from torch import nn

from grmg.policy.backbone import get_cut
from grmg.policy.config import PolicyConfig
from grmg.policy.layers import Resampled, Stack
from grmg.text import EMBED_DIM as TEXT_DIM

ROLES = ("static", "wrist", "goal")
LOCATOR_CUT = "efficientnet-lite0-s8"  # the locator's cells: finer maps place blocks better (backbone_probe.md)


def cells(size: int, stride: int) -> int:
    """Feature cells per side for an image of ``size`` pixels (SAME padding rounds up)."""
    return -(-size // stride)


def role_sizes(config: PolicyConfig) -> dict[str, int]:
    """The encoder's roles and the pixels each is fed at."""
    return {"static": config.static_size, "wrist": config.wrist_size, "goal": config.goal_size}


def feature_roles(config: PolicyConfig) -> dict[str, tuple[str, int]]:
    """Every role whose features the model reads -> (backbone cut, size): the encoder's roles through
    the config's backbone, and with a locator its ``locate`` role, the static camera through the
    stride-8 cut at ``locator_size``, whatever the encoder's backbone."""
    roles = {role: (config.backbone, size) for role, size in role_sizes(config).items()}
    if config.locator_size:
        roles["locate"] = (LOCATOR_CUT, config.locator_size)
    return roles


def expected_coordinates(logits: torch.Tensor) -> torch.Tensor:
    """(N, m*m, K) per-cell logits of K keypoints on a square grid -> (N, 2K): each keypoint's expected
    (x, y) under its softmax over the cells, in [-1, 1] (a spatial softmax)."""
    grid = cell_grid(round(logits.shape[1] ** 0.5), logits)
    return torch.einsum("nck,cj->nkj", logits.softmax(1), grid).flatten(1)


def cell_grid(m: int, like: torch.Tensor) -> torch.Tensor:
    """(m*m, 2) the centres of an m x m grid's cells in row-major order, as (x right, y down) in [-1, 1]."""
    axis = (torch.arange(m, device=like.device, dtype=like.dtype) + 0.5) / m * 2 - 1
    return torch.stack(torch.meshgrid(axis, axis, indexing="xy"), -1).reshape(m * m, 2)


class FeatureEncoder(Resampled):
    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        d = config.enc_dim
        self.film = config.film and config.use_text
        cut = get_cut(config.backbone)
        self.inp = nn.Sequential(nn.LayerNorm(cut.channels), nn.Linear(cut.channels, d))
        grid = {role: cells(size, cut.stride) ** 2 for role, size in role_sizes(config).items()}
        self.pos = nn.ParameterDict({role: nn.Parameter(torch.randn(1, n, d) * 0.02) for role, n in grid.items()})
        self.role = nn.ParameterDict({role: nn.Parameter(torch.randn(d) * 0.02) for role in ROLES})
        self.text_film = nn.Linear(TEXT_DIM, 2 * d)
        self.text_query = nn.Linear(TEXT_DIM, d)
        for layer in (self.text_film, self.text_query):  # start as the identity: no text effect at step 0
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)
        self.text_film.requires_grad_(self.film)
        self.text_query.requires_grad_(self.film)
        self.mix = Stack(config.enc_layers, d, config.enc_heads, config.mlp_ratio, config.dropout)
        c = config
        self.build_resampler(c.enc_dim, c.enc_heads, c.resampler_tokens, c.resampler_layers, c.d_model, c.mlp_ratio,
                             c.dropout)  # fmt: skip
        self.keypoints = c.keypoints
        if c.keypoints:  # built after the resampler: a config without keypoints draws its weights as before
            self.kp_logits = nn.Linear(d, c.keypoints)
            self.kp_proj = nn.Linear(2 * c.keypoints, c.d_model)

    def forward(self, features: torch.Tensor, role: str, text: torch.Tensor, has_text: torch.Tensor) -> torch.Tensor:
        """features (B, ..., C, m, m) of one role, text (B, 384), has_text (B,) -> (B, ..., R, d_model)."""
        lead = features.shape[:-3]
        x = features.reshape(-1, *features.shape[-3:]).flatten(2).transpose(1, 2).float()  # (N, m*m, C)
        x = self.inp(x) + self.pos[role] + self.role[role]
        steer = None
        if self.film:
            per_image = x.shape[0] // text.shape[0]  # the ... dims, flattened after B
            cond = (text * has_text[:, None].to(text.dtype)).repeat_interleave(per_image, 0)
            gamma, beta = self.text_film(cond)[:, None].chunk(2, -1)
            x = x * (1 + gamma) + beta
            steer = self.text_query(cond)[:, None]
        x = self.mix(x)
        tokens = self.resample(x, steer)
        if self.keypoints:
            tokens = tokens + self.kp_proj(expected_coordinates(self.kp_logits(x)))[:, None]
        return tokens.reshape(*lead, -1, self.proj.out_features)
