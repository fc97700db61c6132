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
Per cell: a projection, FiLM by the instruction (which block, which task), two pointwise layers and
``locator_keypoints`` spatial-softmax maps whose expected image coordinates, with the fingers'
opening and the instruction, go through an MLP to two world positions: where the gripper
will next close if it is open now, and where it will next open if it is closed now. The gripper
*command* picks one. The command, not the opening: at the step where the command flips (where the
agent latches its estimate) the fingers are still open, and the scene looks the same as one step
earlier, yet the next keypose jumps from here to where the block is to be put down. Its
output is in the keypose head's units, so the keypose loss, the ``keypose_input`` path and the agent's
latching are the same whichever estimates it. It trains only on the keypose term (its inputs are
frozen features and raw state), so it cannot change what the rest of the policy learns.

Inside the policy's own run, at the trunk's learning rate and steps, its keypoints never start to
follow the block (the estimate's slope on the truth stays near 0.1), so it trains in a stage of its
own on the finished policy, the rest frozen (``grmg train policy --stage locator``: 3000 steps at lr
3e-3). At a task's first step no command has been issued yet; ``Policy.act`` then locates for the
command its own first pass issues, as training does with each step's own command. Off by default
(``locator_size=0``); the shipped policy has one (its model card gives the training commands).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from grmg.policy.backbone import get_cut
from grmg.policy.config import PolicyConfig
from grmg.policy.feature_encoder import LOCATOR_CUT, expected_coordinates
from grmg.policy.state import ABSOLUTE_POS_SCALE, WORKSPACE_CENTRE, keypose_target
from grmg.text import EMBED_DIM as TEXT_DIM

SHARPNESS = 10.0  # the keypoint logits' initial scale


class Locator(nn.Module):
    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.config = config
        d, k = config.locator_dim, config.locator_keypoints
        self.use_text = config.use_text
        channels = get_cut(LOCATOR_CUT).channels
        self.inp = nn.Sequential(nn.LayerNorm(channels), nn.Linear(channels, d))
        self.film = nn.Linear(TEXT_DIM, 2 * d)
        nn.init.zeros_(self.film.weight)  # starts as the identity: no text effect at step 0
        nn.init.zeros_(self.film.bias)
        self.cells = nn.Sequential(nn.GELU(), nn.Linear(d, d), nn.GELU(), nn.Linear(d, k))
        # A learnt sharpness per keypoint. At the initial scale of the logits (about one) a softmax over
        # 256 cells is nearly uniform, every keypoint sits at the centre and its gradient is ~1/256 of a
        # cell's: the maps would take thousands of steps to start peaking on anything.
        self.log_sharpness = nn.Parameter(torch.full((k,), math.log(SHARPNESS)))
        self.text = nn.Linear(TEXT_DIM, d)
        self.out = nn.Sequential(nn.Linear(2 * k + 1 + d, 2 * d), nn.GELU(), nn.Linear(2 * d, 2 * d), nn.GELU(),
                                 nn.Linear(2 * d, 6))  # fmt: skip
        self.film.requires_grad_(self.use_text)
        self.text.requires_grad_(self.use_text)

    def forward(
        self,
        features: torch.Tensor,
        text: torch.Tensor,
        has_text: torch.Tensor,
        states: torch.Tensor,
        command: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """features (B, T, C, m, m) of the ``locate`` role, text (B, 384), has_text (B,), states (B, T, 15)
        raw, command (B, T) the gripper command of each step's phase (1 open, 0 closed; None: open
        where the fingers are more than half open) -> (B, T, 3) the keypose estimate in the keypose
        head's units (``keypose_target``)."""
        b, t = features.shape[:2]
        x = self.inp(features.flatten(0, 1).flatten(2).transpose(1, 2).float())  # (B*T, m*m, d)
        cond = text * (has_text[:, None].to(text.dtype) if self.use_text else 0.0)
        cond = cond.repeat_interleave(t, 0)  # (B*T, 384)
        gamma, beta = self.film(cond)[:, None].chunk(2, -1)
        coords = expected_coordinates(self.cells(x * (1 + gamma) + beta) * self.log_sharpness.exp())  # (B*T, 2K)
        opening = states[..., 7:8].flatten(0, 1) / self.config.gripper_scale
        both = self.out(torch.cat([coords, opening, self.text(cond)], -1)).unflatten(0, (b, t))
        if command is None:
            command = states[..., 7] > 0.5 * self.config.gripper_scale
        world = torch.where(command[..., None] > 0.5, both[..., :3], both[..., 3:])  # open: the next close
        centre = torch.tensor(WORKSPACE_CENTRE, dtype=states.dtype, device=states.device)
        return keypose_target(centre + ABSOLUTE_POS_SCALE * world, states, self.config)
