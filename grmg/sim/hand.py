"""The floating hand: the shared two-finger hand (grmg/sim/gripper.py) with no arm behind it.

This is the simulator's stand-in for human videos (docs/architecture.md, "Partial annotation"): a different
body doing the same tasks in the same scene. The hand hangs on six servoed joints of an invisible
mount, three slides along world x, y, z and three hinges yaw, pitch, roll, all pivoting at the EE
site. So the joint positions *are* the EE pose (``R = Rz(yaw) Ry(pitch) Rx(roll) @ HAND_REST_ROT``,
the same Euler convention as the action) and a pose target becomes joint targets in closed form,
without IK. Position servos with bounded forces, rather than a mocap weld, mean that a hand pressed
against the table or a closed drawer pushes with a limited force, as the arm's torque-limited servos
do, instead of whatever a stiff constraint produces.
"""

from __future__ import annotations

import numpy as np

from grmg.sim.gripper import EE_OFFSET, gripper_actuator_xml, hand_xml
from grmg.sim.rotations import mat_to_euler, rot_x, wrap_angle

SLIDES = ("hand_x", "hand_y", "hand_z")
HINGES = ("hand_yaw", "hand_pitch", "hand_roll")  # applied in this order: Rz @ Ry @ Rx
HAND_JOINTS = SLIDES + HINGES
HAND_REST_ROT = rot_x(np.pi)  # all hinges at zero: fingers pointing down, opening along world y
# Where the arm's HOME_Q puts the EE (tests/test_hand.py checks the two agree), so both embodiments
# start from the same place.
HOME_EE_POS = np.array([0.4896, 0.0, 0.3639])
TILT_LIMIT = 1.4  # rad, pitch and roll; keeps the hinge chain away from its gimbal lock at pi/2
# Largest joint change asked of the servos in one control step. Above the action's saturation
# (5 cm, 0.3 rad), so only far absolute targets (teleop) are slowed by it, as the arm's joint
# velocity limits slow them.
MAX_STEP_POS = 0.08
MAX_STEP_ROT = 0.4
_SLIDE_RANGE = ((0.0, 1.0), (-0.7, 0.7), (0.0, 0.6))  # m, a box around the workspace


def floating_hand_xml(wrist_camera: bool = True) -> str:
    """The mount (at the world origin, so slide positions are EE coordinates) with the hand on it."""
    axes = ("1 0 0", "0 1 0", "0 0 1")
    joints = [
        f'<joint name="{name}" type="slide" axis="{axis}" range="{lo} {hi}" damping="0" armature="0.2"/>'
        for name, axis, (lo, hi) in zip(SLIDES, axes, _SLIDE_RANGE, strict=True)
    ]
    for name, axis in zip(HINGES, ("0 0 1", "0 1 0", "1 0 0"), strict=True):
        limit = "" if name == "hand_yaw" else f' range="{-TILT_LIMIT} {TILT_LIMIT}"'
        joints.append(f'<joint name="{name}" type="hinge" axis="{axis}"{limit} damping="0" armature="0.02"/>')
    # the hand's origin sits EE_OFFSET above the pinch point when it points down
    return (
        '<body name="hand_mount" childclass="robot" gravcomp="1">'
        '<inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>'
        + "".join(joints)
        + hand_xml(f"0 0 {EE_OFFSET}", "0 1 0 0", wrist_camera)
        + "</body>"
    )


def floating_hand_actuators_xml() -> str:
    """Position servos on the six mount joints, then the gripper servo."""
    servos = [
        f'<position name="act_{name}" joint="{name}" kp="4000" kv="120" forcerange="-150 150"/>' for name in SLIDES
    ]
    servos += [f'<position name="act_{name}" joint="{name}" kp="60" kv="2.5" forcerange="-15 15"/>' for name in HINGES]
    servos.append(gripper_actuator_xml())
    return "<actuator>" + "".join(servos) + "</actuator>"


def pose_to_joints(pos: np.ndarray, rot: np.ndarray, near_yaw: float = 0.0) -> np.ndarray:
    """Mount joint positions (x, y, z, yaw, pitch, roll) that put the EE at ``pos``/``rot``. Yaw is
    unbounded, so the one closest to ``near_yaw`` is chosen (no full turns); tilt saturates."""
    roll, pitch, yaw = mat_to_euler(rot @ HAND_REST_ROT.T)
    yaw = near_yaw + wrap_angle(yaw - near_yaw)
    tilt = np.clip([pitch, roll], -TILT_LIMIT, TILT_LIMIT)
    return np.array([*pos, yaw, *tilt])


def joint_targets(q_now: np.ndarray, target_pos: np.ndarray, target_rot: np.ndarray) -> np.ndarray:
    """Servo targets that move the mount from ``q_now`` towards the target pose in one control step."""
    goal = pose_to_joints(target_pos, target_rot, near_yaw=float(q_now[3]))
    step = goal - q_now
    step[:3] = np.clip(step[:3], -MAX_STEP_POS, MAX_STEP_POS)
    step[3:] = np.clip(step[3:], -MAX_STEP_ROT, MAX_STEP_ROT)
    return q_now + step
