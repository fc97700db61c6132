"""Turning the gizmo's absolute EE target into the 7-D delta action that is both executed and recorded.

The episode format stores the 7-D action (docs/architecture.md, "Actions and observations"):
``[dx, dy, dz, droll, dpitch, dyaw, gripper]`` with the deltas in the *current EE frame* and the
rotation delta as ``Rz(yaw) Ry(pitch) Rx(roll)``. Teleop could drive the arm with
``TabletopEnv.move_ee_to`` and afterwards write down the delta between the achieved poses, but that
delta is only what happened, not what was commanded: replaying it through ``env.step`` lands short
wherever the arm lagged, and the error accumulates. So the workbench does the opposite: each control
step it converts the target into the delta *towards* it (``grmg.sim.ee_delta``, the expert's
conversion too), already within the action limits that ``env.step`` would clip to, and executes
exactly that delta with ``env.step``. The recorded action is then the executed action, bit for bit,
and replaying an episode's actions from its start state reproduces its trajectory (the test checks
it) -- the same semantics as the scripted expert's and the policy's actions, so all three sources
mix in training.
"""

from __future__ import annotations

import numpy as np

from grmg.sim.ee_delta import ee_delta
from grmg.sim.rotations import quat_to_mat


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
    arm = ee_delta(ee_pos, ee_rot, target_pos, quat_to_mat(target_quat))
    return np.concatenate([arm, [float(np.clip(gripper, 0.0, 1.0))]])
