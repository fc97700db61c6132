"""A Franka-like 7-DoF arm carrying the shared two-finger hand (grmg/sim/gripper.py), built from
primitive geoms.

The kinematic chain follows the Panda's published DH parameters (link offsets 0.333, 0.316,
0.0825, 0.384, 0.088, 0.107 m) and joint limits, so reachability and posture behave like the real
arm that CALVIN-style work uses. Links are capsules between joint origins. Every link has gravity
compensation, so stiff joint position servos track what the IK asks for.
"""

from __future__ import annotations

import numpy as np

from grmg.sim.gripper import ROBOT_DEFAULTS, gripper_actuator_xml, hand_xml

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
HOME_Q = np.array([0.0, -0.2, 0.0, -2.2, 0.0, 2.0, np.pi / 4])
JOINT_RANGES = (
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
)
JOINT_VEL_LIMITS = np.array([2.0, 2.0, 2.0, 2.0, 2.5, 2.5, 2.5])

# body name, position in parent, quaternion in parent, capsule end (to the next joint) or None
_CHAIN = (
    ("link1", "0 0 0.333", "1 0 0 0", None),
    ("link2", "0 0 0", "0.7071068 -0.7071068 0 0", "0 -0.316 0"),
    ("link3", "0 -0.316 0", "0.7071068 0.7071068 0 0", "0.0825 0 0"),
    ("link4", "0.0825 0 0", "0.7071068 0.7071068 0 0", "-0.0825 0.384 0"),
    ("link5", "-0.0825 0.384 0", "0.7071068 -0.7071068 0 0", None),
    ("link6", "0 0 0", "0.7071068 0.7071068 0 0", "0.088 0 0"),
    ("link7", "0.088 0 0", "0.7071068 0.7071068 0 0", "0 0 0.107"),
)
_RADII = (0.06, 0.055, 0.055, 0.05, 0.05, 0.045, 0.04)


def arm_body_xml(wrist_camera: bool = True) -> str:
    """The arm's <body> tree, rooted at the world origin (the base sits on the table top)."""
    opening = []
    closing = []
    for (name, pos, quat, capsule_end), radius, (lo, hi) in zip(_CHAIN, _RADII, JOINT_RANGES, strict=True):
        geom = (
            f'<geom type="capsule" fromto="0 0 0 {capsule_end}" size="{radius}" class="robot_col"/>'
            if capsule_end
            else f'<geom type="sphere" size="{radius}" class="robot_col"/>'
        )
        index = name[-1]
        opening.append(
            f'<body name="{name}" pos="{pos}" quat="{quat}" gravcomp="1">'
            f'<joint name="joint{index}" range="{lo} {hi}"/>{geom}'
        )
        closing.append("</body>")
    return (
        '<body name="link0" childclass="robot" pos="0 0 0">'
        '<geom type="cylinder" pos="0 0 0.06" size="0.08 0.06" class="robot_col" rgba="0.3 0.3 0.32 1"/>'
        '<geom type="capsule" fromto="0 0 0.1 0 0 0.29" size="0.06" class="robot_col"/>'
        + "".join(opening)
        + hand_xml("0 0 0.107", "0.9238795 0 0 -0.3826834", wrist_camera)
        + "".join(closing)
        + "</body>"
    )


def arm_actuators_xml() -> str:
    """Joint position servos (Panda-like torque limits) and one tendon-driven gripper servo."""
    servos = []
    for i, joint in enumerate(ARM_JOINTS):
        kp, limit = (4500, 87) if i < 4 else (2000, 12)
        servos.append(
            f'<position name="act_{joint}" joint="{joint}" kp="{kp}" kv="{kp // 40}" '
            f'forcerange="-{limit} {limit}" inheritrange="1"/>'
        )
    servos.append(gripper_actuator_xml())
    return "<actuator>" + "".join(servos) + "</actuator>"


def ik_model_xml() -> str:
    """The arm alone, for mink: IK never needs the objects, and a small model solves faster."""
    return f"""
<mujoco model="arm_ik">
  <compiler angle="radian"/>
  <default>{ROBOT_DEFAULTS}</default>
  <worldbody>{arm_body_xml(wrist_camera=False)}</worldbody>
</mujoco>"""
