"""Turning the gizmo's absolute EE target into the 7-D delta action that is both executed and recorded.

The episode format stores DESIGN's action: ``[dx, dy, dz, droll, dpitch, dyaw, gripper]`` with the
deltas in the *current EE frame* and the rotation delta as ``Rz(yaw) Ry(pitch) Rx(roll)``. Teleop
could drive the arm with ``TabletopEnv.move_ee_to`` and afterwards write down the delta between the
achieved poses, but that delta is only what happened, not what was commanded: replaying it through
``env.step`` lands short wherever the arm lagged, and the error accumulates. So the workbench does
the opposite: each control step it converts the target into the delta *towards* it, already within
the action limits that ``env.step`` would clip to, and executes exactly that delta with
``env.step``. The recorded action is then the executed action, bit for bit, and replaying an
episode's actions from its start state reproduces its trajectory (the test checks it) -- the same
semantics as the scripted expert's and the policy's actions, so all three sources mix in training.

A far target is approached along the straight line and the rotation geodesic, scaled down as a whole
(not clipped per axis, which would bend the path) so that no component exceeds its limit.
"""

from __future__ import annotations

import mink
import numpy as np

from grmg.sim.env import MAX_DPOS, MAX_DROT
from grmg.sim.rotations import mat_to_euler, quat_to_mat


def teleop_action(
    ee_pos: np.ndarray,
    ee_rot: np.ndarray,
    target_pos: np.ndarray,
    target_quat: np.ndarray,
    gripper: float,
) -> np.ndarray:
    """The 7-D action that moves the EE from ``(ee_pos, ee_rot)`` towards the target pose in one
    control step; ``target_quat`` is w, x, y, z (MuJoCo's and viser's order); ``gripper`` 1 open, 0
    closed. Every component is within the limits ``env.step`` clips to, so it runs unchanged."""
    dpos = ee_rot.T @ (np.asarray(target_pos, dtype=float) - ee_pos)
    biggest = float(np.max(np.abs(dpos)))
    if biggest > MAX_DPOS:  # the clip only absorbs the scaling's last-bit rounding
        dpos = np.clip(dpos * (MAX_DPOS / biggest), -MAX_DPOS, MAX_DPOS)
    tangent = mink.SO3.from_matrix(ee_rot.T @ quat_to_mat(target_quat)).log()
    # Euler angles and the rotation vector agree to first order, so scaling the rotation vector to
    # the limit is nearly right; shrinking a little more settles the second-order excess.
    scale = min(1.0, MAX_DROT / max(float(np.max(np.abs(tangent))), 1e-12))
    drot = mat_to_euler(mink.SO3.exp(tangent * scale).as_matrix())
    while float(np.max(np.abs(drot))) > MAX_DROT:
        scale *= 0.9
        drot = mat_to_euler(mink.SO3.exp(tangent * scale).as_matrix())
    return np.concatenate([dpos, drot, [float(np.clip(gripper, 0.0, 1.0))]])
