"""A Franka-like 7-DoF arm with a parallel two-finger gripper, built from primitive geoms.

The kinematic chain follows the Panda's published DH parameters (link offsets 0.333, 0.316,
0.0825, 0.384, 0.088, 0.107 m) and joint limits, so reachability and posture behave like the real
arm that CALVIN-style work uses. Links are capsules between joint origins; the fingers are boxes
that hold objects by friction alone (no welds or attachment tricks). Every link has gravity
compensation, so stiff joint position servos track what the IK asks for.
"""

from __future__ import annotations

import numpy as np

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_left", "finger_right")
EE_SITE = "ee"
HOME_Q = np.array([0.0, -0.2, 0.0, -2.2, 0.0, 2.0, np.pi / 4])
FINGER_MAX = 0.04  # per finger: fully open gripper is 8 cm wide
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
# Pinch point between the fingertips, in the hand frame.
EE_OFFSET = 0.1034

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


def _hand_xml(wrist_camera: bool) -> str:
    camera = '<camera name="wrist" pos="0.065 0 0.0" xyaxes="0 1 0 0.98 0 0.2" fovy="80"/>' if wrist_camera else ""
    finger = (
        '<joint name="{name}" type="slide" axis="0 1 0" range="0 {fmax}" damping="2" armature="0.01"/>'
        '<geom name="{name}_pad" type="box" pos="0 0.008 0.027" size="0.018 0.008 0.027" '
        'rgba="0.15 0.15 0.15 1" friction="1.5 0.02 0.002" condim="6" class="arm_col" mass="0.05"/>'
    )
    return f"""
<body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834" gravcomp="1">
  <geom type="box" pos="0 0 0.028" size="0.025 0.09 0.028" rgba="0.92 0.92 0.92 1" class="arm_col" mass="0.6"/>
  <site name="{EE_SITE}" pos="0 0 {EE_OFFSET}" size="0.006" rgba="1 0.3 0.3 0.6" group="4"/>
  {camera}
  <body name="finger_left_body" pos="0 0 0.0584" gravcomp="1">
    {finger.format(name="finger_left", fmax=FINGER_MAX)}
  </body>
  <body name="finger_right_body" pos="0 0 0.0584" quat="0 0 0 1" gravcomp="1">
    {finger.format(name="finger_right", fmax=FINGER_MAX)}
  </body>
</body>"""


def arm_body_xml(wrist_camera: bool = True) -> str:
    """The arm's <body> tree, rooted at the world origin (the base sits on the table top)."""
    opening = []
    closing = []
    for (name, pos, quat, capsule_end), radius, (lo, hi) in zip(_CHAIN, _RADII, JOINT_RANGES, strict=True):
        geom = (
            f'<geom type="capsule" fromto="0 0 0 {capsule_end}" size="{radius}" class="arm_col"/>'
            if capsule_end
            else f'<geom type="sphere" size="{radius}" class="arm_col"/>'
        )
        index = name[-1]
        opening.append(
            f'<body name="{name}" pos="{pos}" quat="{quat}" gravcomp="1">'
            f'<joint name="joint{index}" range="{lo} {hi}"/>{geom}'
        )
        closing.append("</body>")
    return (
        '<body name="link0" childclass="arm" pos="0 0 0">'
        '<geom type="cylinder" pos="0 0 0.06" size="0.08 0.06" class="arm_col" rgba="0.3 0.3 0.32 1"/>'
        '<geom type="capsule" fromto="0 0 0.1 0 0 0.29" size="0.06" class="arm_col"/>'
        + "".join(opening)
        + _hand_xml(wrist_camera)
        + "".join(closing)
        + "</body>"
    )


ARM_DEFAULTS = """
<default class="arm">
  <joint damping="1" armature="0.1"/>
  <default class="arm_col">
    <geom contype="2" conaffinity="1" rgba="0.95 0.95 0.95 1" density="600"/>
  </default>
</default>"""


def arm_actuators_xml() -> str:
    """Joint position servos (Panda-like torque limits) and one tendon-driven gripper servo."""
    servos = []
    for i, joint in enumerate(ARM_JOINTS):
        kp, limit = (4500, 87) if i < 4 else (2000, 12)
        servos.append(
            f'<position name="act_{joint}" joint="{joint}" kp="{kp}" kv="{kp // 40}" '
            f'forcerange="-{limit} {limit}" inheritrange="1"/>'
        )
    servos.append(
        f'<position name="act_gripper" tendon="gripper" kp="600" kv="15" ctrlrange="0 {FINGER_MAX}" '
        'forcerange="-40 40"/>'
    )
    return "<actuator>" + "".join(servos) + "</actuator>"


GRIPPER_COUPLING = """
<tendon><fixed name="gripper">
  <joint joint="finger_left" coef="0.5"/><joint joint="finger_right" coef="0.5"/>
</fixed></tendon>
<equality><joint joint1="finger_left" joint2="finger_right" solimp="0.95 0.99 0.001" solref="0.005 1"/></equality>"""


def ik_model_xml() -> str:
    """The arm alone, for mink: IK never needs the objects, and a small model solves faster."""
    return f"""
<mujoco model="arm_ik">
  <compiler angle="radian"/>
  <default>{ARM_DEFAULTS}</default>
  <worldbody>{arm_body_xml(wrist_camera=False)}</worldbody>
</mujoco>"""
