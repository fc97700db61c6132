"""The policy's input and output conversions: relative state in, scaled EE-frame actions out.

State relative to the first frame of the window (docs/architecture.md, "Policy"). The raw 15-vector is
``[ee_pos 3, ee_quat wxyz 4, gripper width 1, joints 7]`` in the world frame. With ``p0, R0`` the
first step's EE pose, step ``t`` becomes

    dp    = R0^T (p_t - p0) / state_pos_scale     position change, in the first step's EE frame
    R_rel = R0^T R_t                               orientation change, in the first step's EE frame
    rot6  = first two columns of R_rel             (continuous, unlike Euler angles or quaternions)
    g     = width_t / gripper_scale                absolute: "how open" means the same everywhere

10 numbers. Expressing the change in the first EE frame (not the world frame) makes the state
invariant to where the window starts, like the actions, which are deltas in the current EE frame.
Joint angles are left out: they are absolute, so they would tie the policy to the arm's pose in the
world that the relative state deliberately removes (GR-1 likewise feeds only the EE pose and gripper).

With ``absolute_state`` the policy also gets the pose in the world frame, 9 more numbers:

    (p_t - WORKSPACE_CENTRE) / ABSOLUTE_POS_SCALE, and the first two columns of R_t

The relative part says how the arm moved within the window; only the absolute part says how high
the fingers are above the table, which decides when to close them, and where the arm is relative
to the furniture, which the relative state deliberately forgets.

Actions. The arm part ``(dx, dy, dz, droll, dpitch, dyaw)`` is divided by ``action_pos_scale`` /
``action_rot_scale`` (the expert's largest step, by default) so the regression targets are of order
one; ``action_yaw_scale`` gives the yaw its own scale. The gripper stays a 1/0 (open/closed) target
of a logit.
"""

from __future__ import annotations

import torch

from grmg.episodes.channels import STORED_STATE_DIM
from grmg.policy.config import PolicyConfig

STATE_FEATURE_DIM = 10  # the relative state per step: dp 3 + rot6 6 + gripper 1
ABSOLUTE_DIM = 9  # world position 3 + world rot6 6
WORKSPACE_CENTRE = (0.45, 0.0, 0.2)  # m: above the middle of the table, in the world frame
ABSOLUTE_POS_SCALE = 0.2  # m: the workspace's half-extent, so positions are of order one


def state_dim(config: PolicyConfig) -> int:
    """What the model sees per step: the relative state, then the absolute pose when configured."""
    return STATE_FEATURE_DIM + (ABSOLUTE_DIM if config.absolute_state else 0)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions ``(w, x, y, z)`` (normalised here) -> (..., 3, 3) rotation matrices."""
    w, x, y, z = torch.nn.functional.normalize(q, dim=-1).unbind(-1)
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )
    return torch.stack([torch.stack(r, -1) for r in rows], -2)


def _rot6(rot: torch.Tensor) -> torch.Tensor:
    return rot[..., :, :2].transpose(-1, -2).reshape(*rot.shape[:-2], 6)  # column 1 then column 2


def state_features(states: torch.Tensor, config: PolicyConfig) -> torch.Tensor:
    """(B, T, 15) raw states -> (B, T, state_dim(config)): relative, then absolute when configured."""
    rel = relative_state(states, config)
    if not config.absolute_state:
        return rel
    centre = torch.tensor(WORKSPACE_CENTRE, dtype=states.dtype, device=states.device)
    pos = (states[..., :3] - centre) / ABSOLUTE_POS_SCALE
    return torch.cat([rel, pos, _rot6(quat_to_matrix(states[..., 3:7]))], -1)


def relative_state(states: torch.Tensor, config: PolicyConfig) -> torch.Tensor:
    """(B, T, 15) raw world-frame states -> (B, T, 10) relative to each window's step 0."""
    if states.shape[-1] != STORED_STATE_DIM:
        raise ValueError(f"states must have {STORED_STATE_DIM} values per step, got shape {tuple(states.shape)}")
    pos, rot = states[..., :3], quat_to_matrix(states[..., 3:7])
    r0_t = rot[:, :1].transpose(-1, -2)  # (B, 1, 3, 3): R0^T
    dp = (r0_t @ (pos - pos[:, :1]).unsqueeze(-1)).squeeze(-1) / config.state_pos_scale
    rel = r0_t @ rot
    rot6 = _rot6(rel)
    grip = states[..., 7:8] / config.gripper_scale
    return torch.cat([dp, rot6, grip], -1)


def keypose_target(keypose: torch.Tensor, states: torch.Tensor, config: PolicyConfig) -> torch.Tensor:
    """(..., 3) world-frame keypose, (..., 15) raw states -> (..., 3) what the keypose head is trained
    to output: the keypose's world-frame offset from the EE over ``keypose_scale``."""
    return (keypose - states[..., :3]) / config.keypose_scale


def keypose_estimate(head: torch.Tensor, states: torch.Tensor, config: PolicyConfig) -> torch.Tensor:
    """(..., 3) keypose-head outputs, (..., 15) raw states -> (..., 3) the world-frame keypose they
    estimate: the inverse of ``keypose_target``."""
    return states[..., :3] + head * config.keypose_scale


def keypose_offset(keypose: torch.Tensor, states: torch.Tensor, config: PolicyConfig) -> torch.Tensor:
    """(B, T, 3) world-frame keypose, (B, T, 15) raw states -> (B, T, 3): the keypose as seen from
    each step's EE, in its frame (the frame the actions are in) over ``state_pos_scale``."""
    rot_t = quat_to_matrix(states[..., 3:7]).transpose(-1, -2)
    return (rot_t @ (keypose - states[..., :3]).unsqueeze(-1)).squeeze(-1) / config.state_pos_scale


def _arm_scale(config: PolicyConfig, like: torch.Tensor) -> torch.Tensor:
    p, r = config.action_pos_scale, config.action_rot_scale
    yaw = config.action_yaw_scale or r
    return torch.tensor([p, p, p, r, r, yaw], dtype=like.dtype, device=like.device)


def normalise_arm(actions: torch.Tensor, config: PolicyConfig) -> torch.Tensor:
    """(..., 7) env actions -> (..., 6) scaled arm regression targets."""
    return actions[..., :6] / _arm_scale(config, actions)


def to_env_actions(arm: torch.Tensor, gripper_logit: torch.Tensor, config: PolicyConfig) -> torch.Tensor:
    """Model outputs (..., 6) scaled arm and (...,) gripper logits -> (..., 7) env actions with the
    gripper thresholded to 1 (open) / 0 (closed) at probability 0.5, as the controller expects."""
    grip = (gripper_logit > 0).to(arm.dtype).unsqueeze(-1)
    return torch.cat([arm * _arm_scale(config, arm), grip], -1)
