"""The EE-frame delta towards a target pose: the one conversion from "where the end effector should
go" to the 6 arm numbers of an action, shared by the scripted expert and the workbench's teleop.

An action's arm part is ``[dx, dy, dz, droll, dpitch, dyaw]`` in the *current EE frame*, the rotation
as ``Rz(yaw) Ry(pitch) Rx(roll)`` (``TabletopEnv.step``). A position too far for one step is
approached along the straight line, the step scaled down as a whole (not clipped per axis, which
would bend the path). The rotation's angles are clipped per axis: every axis keeps correcting at its
limit while the others finish, which is how the expert's demonstrations (and the checkpoints trained
on them) were made. Every component is then within what ``env.step`` clips to, so the delta runs
unchanged and what is executed is what was asked for.
"""

from __future__ import annotations

import numpy as np

from grmg.sim.env import MAX_DPOS, MAX_DROT
from grmg.sim.rotations import mat_to_euler


def ee_delta(
    ee_pos: np.ndarray,
    ee_rot: np.ndarray,
    target_pos: np.ndarray,
    target_rot: np.ndarray,
    max_step: float | None = None,
    max_drot: float = MAX_DROT,
) -> np.ndarray:
    """The 6 arm numbers that move the EE from ``(ee_pos, ee_rot)`` (world frame, 3x3 rotation)
    towards ``(target_pos, target_rot)`` in one control step. ``max_step`` bounds the length of the
    position step (the expert's speed); every position component stays within ``MAX_DPOS`` and every
    angle within ``max_drot`` (at most ``MAX_DROT``)."""
    step = np.asarray(target_pos, dtype=float) - ee_pos
    dist = float(np.linalg.norm(step))
    if max_step is not None and dist > max_step:
        step = step * (max_step / dist)
    dpos = ee_rot.T @ step
    biggest = float(np.max(np.abs(dpos)))
    if biggest > MAX_DPOS:  # the clip only absorbs the scaling's last-bit rounding
        dpos = np.clip(dpos * (MAX_DPOS / biggest), -MAX_DPOS, MAX_DPOS)
    limit = min(max_drot, MAX_DROT)
    return np.concatenate([dpos, np.clip(mat_to_euler(ee_rot.T @ target_rot), -limit, limit)])
