"""The locator: where the next keypose is, read from the scene alone.

The keypose head on the trunk's [ACT] token sees the goal image, and in training the goal is a real
future frame that shows the gripper at the block: reading the gripper off the goal is easier than
finding the block in the scene, so that is what the trunk learns (``first_actions_goal_current.md``:
given the current frame as its goal, the head's estimate does not depend on where the block is).
A generated goal that does not place the gripper right then sends the arm to the wrong place.

The locator cannot take that shortcut: it reads only the current static frame's stride-8 cells
(``feature_roles``' ``locate`` role, 16x16 cells at 128 px), the instruction and how open the
fingers are. Not the EE's position either: most training steps are on the way to the target, where
"a bit ahead of the EE" is nearly right without looking at the scene at all.
Per cell: a projection and FiLM by the instruction (which block, which task). Two heads then give two
world positions, where the gripper will next close if it is open now and where it will next open
if it is closed now, and the gripper *command* picks one:

- ``keypoints`` (``Locator``): two pointwise layers, ``locator_keypoints`` spatial-softmax maps, and
  their expected image coordinates with the fingers' opening and the instruction through an MLP.
  Where the demonstrations choose between blocks (stacking takes any free block and puts it on any
  other) it learns the mean of the candidates: on stack_blocks it closes between the blocks.
- ``cells`` (``CellLocator``): a mixture with one component per cell, each a point on the static
  camera's ray through that cell, so each candidate block's cell learns its block and the most
  likely cell is one of them.

The command, not the opening: at the step where the command flips (where the agent latches its
estimate) the fingers are still open, and the scene looks the same as one step earlier, yet the
next keypose jumps from here to where the block is to be put down. Either head's output is in the
keypose head's units, so the ``keypose_input`` path and the agent's latching are the same whichever
estimates it. It trains only on the keypose term (its inputs are frozen features and raw state), so
it cannot change what the rest of the policy learns.

Inside the policy's own run, at the trunk's learning rate and steps, its keypoints never start to
follow the block (the estimate's slope on the truth stays near 0.1), so it trains in a stage of its
own on the finished policy, the rest frozen (``grmg train policy --stage locator``: 3000 steps at lr
3e-3). At a task's first step no command has been issued yet; ``Policy.act`` then locates for the
command its own first pass issues, as training does with each step's own command. Off by default
(``locator_size=0``); the shipped policy has one (its model card gives the training commands).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from grmg.policy.backbone import get_cut
from grmg.policy.config import PolicyConfig
from grmg.policy.feature_encoder import LOCATOR_CUT, cell_grid, expected_coordinates
from grmg.policy.state import ABSOLUTE_POS_SCALE, WORKSPACE_CENTRE, keypose_target
from grmg.sim.scene import STATIC_CAMERA_FOVY, STATIC_CAMERA_POS, static_camera_axes
from grmg.text import EMBED_DIM as TEXT_DIM

SHARPNESS = 10.0  # the keypoint logits' initial scale
CELL_HEIGHT = (0.05, 0.1)  # m: a cell's keypose height starts at the first and moves by the second per unit
CAMERA_AXES = static_camera_axes()  # the static camera's right, up, forward: what CellLocator casts rays from
CAMERA_TAN = math.tan(math.radians(STATIC_CAMERA_FOVY) / 2)


def opening_commands(states: torch.Tensor, config: PolicyConfig) -> torch.Tensor:
    """(..., T) True where a step's fingers are more than half open: the command a locator told no
    command locates for (``Policy.act`` compares it with the one its first pass issues)."""
    return states[..., 7] > 0.5 * config.gripper_scale


@dataclass
class Located:
    """What a locator gives the policy: the keypose estimate and, from a ``cells`` locator, the
    mixture its loss is taken on (``grmg.policy.losses``)."""

    estimate: torch.Tensor  # (B, T, 3) in the keypose head's units
    log_weights: torch.Tensor | None = None  # (B, T, m*m) log-probability that the keypose is a cell's
    means: torch.Tensor | None = None  # (B, T, m*m, 3) each cell's keypose, in the keypose head's units


class _Locator(nn.Module):
    """What both locators share: each cell's features, projected and FiLM-ed by the instruction."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.config = config
        d = config.locator_dim
        self.use_text = config.use_text
        channels = get_cut(LOCATOR_CUT).channels
        self.inp = nn.Sequential(nn.LayerNorm(channels), nn.Linear(channels, d))
        self.film = nn.Linear(TEXT_DIM, 2 * d)
        nn.init.zeros_(self.film.weight)  # starts as the identity: no text effect at step 0
        nn.init.zeros_(self.film.bias)
        self.film.requires_grad_(self.use_text)

    def _cells(self, features: torch.Tensor, text: torch.Tensor, has_text: torch.Tensor):
        """features (B, T, C, m, m), text (B, 384), has_text (B,) -> ((B*T, m*m, d) the instruction-
        conditioned cells, (B*T, 384) the instruction, zero where there is none or text is ablated)."""
        t = features.shape[1]
        x = self.inp(features.flatten(0, 1).flatten(2).transpose(1, 2).float())  # (B*T, m*m, d)
        cond = text * (has_text[:, None].to(text.dtype) if self.use_text else 0.0)
        cond = cond.repeat_interleave(t, 0)  # (B*T, 384)
        gamma, beta = self.film(cond)[:, None].chunk(2, -1)
        return x * (1 + gamma) + beta, cond

    def forward(
        self,
        features: torch.Tensor,
        text: torch.Tensor,
        has_text: torch.Tensor,
        states: torch.Tensor,
        command: torch.Tensor | None = None,
        shift: torch.Tensor | None = None,
    ) -> Located:
        """features (B, T, C, m, m) of the ``locate`` role, text (B, 384), has_text (B,), states (B, T, 15)
        raw, command (B, T) the gripper command of each step's phase (1 open, 0 closed; None: open
        where the fingers are more than half open), shift (B, 2) how far each sample's frames were
        shifted, in ``cell_grid`` units (None: not shifted, as in closed loop)."""
        x, cond = self._cells(features, text, has_text)
        if command is None:
            command = opening_commands(states, self.config)
        return self._read(x, cond, states, command > 0.5, shift)

    def _read(self, x, cond, states, open_, shift) -> Located:
        """The head on the cells (B*T, m*m, d), the instruction (B*T, 384), states (B, T, 15) and the
        open-phase steps (B, T)."""
        raise NotImplementedError


class Locator(_Locator):
    """Spatial-softmax keypoints, then an MLP to the keypose: one estimate per phase, which is the
    mean of the targets where the demonstrations choose between objects (``CellLocator`` is not)."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__(config)
        d, k = config.locator_dim, config.locator_keypoints
        self.cells = nn.Sequential(nn.GELU(), nn.Linear(d, d), nn.GELU(), nn.Linear(d, k))
        # A learnt sharpness per keypoint. At the initial scale of the logits (about one) a softmax over
        # 256 cells is nearly uniform, every keypoint sits at the centre and its gradient is ~1/256 of a
        # cell's: the maps would take thousands of steps to start peaking on anything.
        self.log_sharpness = nn.Parameter(torch.full((k,), math.log(SHARPNESS)))
        self.text = nn.Linear(TEXT_DIM, d)
        self.out = nn.Sequential(nn.Linear(2 * k + 1 + d, 2 * d), nn.GELU(), nn.Linear(2 * d, 2 * d), nn.GELU(),
                                 nn.Linear(2 * d, 6))  # fmt: skip
        self.text.requires_grad_(self.use_text)

    def _read(self, x, cond, states, open_, shift) -> Located:
        """``shift`` is not used: a shifted copy moves the keypoints, as the jitter means it to."""
        b, t = states.shape[:2]
        coords = expected_coordinates(self.cells(x) * self.log_sharpness.exp())  # (B*T, 2K)
        opening = states[..., 7:8].flatten(0, 1) / self.config.gripper_scale
        both = self.out(torch.cat([coords, opening, self.text(cond)], -1)).unflatten(0, (b, t))
        world = torch.where(open_[..., None], both[..., :3], both[..., 3:])
        centre = torch.tensor(WORKSPACE_CENTRE, dtype=states.dtype, device=states.device)
        return Located(keypose_target(centre + ABSOLUTE_POS_SCALE * world, states, self.config))


class CellLocator(_Locator):
    """A mixture over the cells: each cell says how likely the keypose is to be its own, and where.

    Where a demonstration picks one of several blocks (stacking takes any free block and puts it on
    any other), one regression learns the mean of the candidates, which is none of them. Here every
    cell has its own keypose, a point on the static camera's ray through the cell (moved by up to
    a cell across the image, at a height of its own), and a logit; the loss is the mixture's
    negative log-likelihood (Gaussian, sigma ``keypose_scale``), so each candidate block's cell
    learns its block and the logits learn how often each is chosen. The estimate is the most likely
    cell's keypose. The rays come from the camera's pose in the scene (``grmg.sim.scene``); a
    training copy shifted by the feature cache's jitter says by how much (``shift``), so the rays
    are cast through the pixels the cells really show."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__(config)
        d, m = config.locator_dim, config.locator_size // get_cut(LOCATOR_CUT).stride
        self.position = nn.Parameter(torch.randn(m * m, d) * 0.02)
        self.opening = nn.Linear(1, d)
        self.context = nn.Linear(d, d)  # the mean over the cells: what the rest of the scene holds
        self.head = nn.Sequential(nn.GELU(), nn.Linear(d, d), nn.GELU(), nn.Linear(d, 8))  # per phase: logit, du, dv, z
        nn.init.zeros_(self.head[-1].weight)  # every cell starts at its centre, at the first CELL_HEIGHT
        nn.init.zeros_(self.head[-1].bias)

    def _read(self, x, cond, states, open_, shift) -> Located:
        (b, t), m = states.shape[:2], round(x.shape[1] ** 0.5)
        opening = states[..., 7:8].flatten(0, 1)[:, None] / self.config.gripper_scale  # (B*T, 1, 1)
        x = x + self.position + self.opening(opening) + self.context(x.mean(1, keepdim=True))
        out = self.head(x).unflatten(-1, (2, 4))  # (B*T, m*m, phase, 4)
        uv = cell_grid(m, x)[:, None] + torch.tanh(out[..., 1:3]) * (2 / m)  # (B*T, m*m, phase, 2)
        if shift is not None:
            uv = uv + shift.to(uv.dtype).repeat_interleave(t, 0)[:, None, None]
        height = CELL_HEIGHT[0] + CELL_HEIGHT[1] * out[..., 3]
        world = cast_rays(uv, height).unflatten(0, (b, t))  # (B, T, m*m, 2, 3)
        phase = lambda v: torch.where(open_[..., None, None], v[..., 0, :], v[..., 1, :])  # noqa: E731
        means = keypose_target(phase(world), states[:, :, None], self.config)  # (B, T, m*m, 3)
        log_weights = phase(out[..., :1].unflatten(0, (b, t))).squeeze(-1).log_softmax(-1)
        best = log_weights.argmax(-1)[..., None, None].expand(-1, -1, 1, 3)
        return Located(means.gather(2, best).squeeze(2), log_weights, means)


def cast_rays(uv: torch.Tensor, height: torch.Tensor) -> torch.Tensor:
    """(..., 2) static-camera image points (x right, y down, in [-1, 1]), (...) heights -> (..., 3)
    the world points at those heights on the camera's rays through them."""
    right, up, forward = torch.as_tensor(CAMERA_AXES, dtype=uv.dtype, device=uv.device)
    pos = torch.as_tensor(STATIC_CAMERA_POS, dtype=uv.dtype, device=uv.device)
    ray = forward + CAMERA_TAN * (uv[..., :1] * right - uv[..., 1:] * up)
    return pos + ray * ((height - pos[2]) / ray[..., 2])[..., None]


def make_locator(config: PolicyConfig) -> _Locator:
    """The locator ``config.locator_head`` names."""
    return CellLocator(config) if config.locator_head == "cells" else Locator(config)
