"""The parallel two-finger hand with its wrist camera: the part every embodiment shares.

The arm carries it on its flange; the floating ``hand`` embodiment carries it on six servoed
joints and nothing else. Both build it from :func:`hand_xml`, so the geometry that grasps blocks
by friction, the EE site the controller and the tasks reason about, and the wrist camera's view are
the same by construction, not by keeping two copies in step.
"""

from __future__ import annotations

EE_SITE = "ee"
FINGER_JOINTS = ("finger_left", "finger_right")
FINGER_MAX = 0.04  # per finger: fully open gripper is 8 cm wide
GRIPPER_ACTUATOR = "act_gripper"
# Pinch point between the fingertips, in the hand frame.
EE_OFFSET = 0.1034

# Joint and collision defaults of every robot part. Robot geoms (contype 2, conaffinity 1) touch the
# props and the table but never each other, so fingers and links need no exclusion lists.
ROBOT_DEFAULTS = """
<default class="robot">
  <joint damping="1" armature="0.1"/>
  <default class="robot_col">
    <geom contype="2" conaffinity="1" rgba="0.95 0.95 0.95 1" density="600"/>
  </default>
</default>"""


def hand_xml(pos: str, quat: str, wrist_camera: bool = True) -> str:
    """The hand body (palm, two sliding finger pads, EE site, optional wrist camera) placed at
    ``pos``/``quat`` in its parent body. Every body compensates gravity, like the real Panda's."""
    camera = '<camera name="wrist" pos="0.065 0 0.0" xyaxes="0 1 0 0.98 0 0.2" fovy="80"/>' if wrist_camera else ""
    finger = (
        '<joint name="{name}" type="slide" axis="0 1 0" range="0 {fmax}" damping="2" armature="0.01"/>'
        '<geom name="{name}_pad" type="box" pos="0 0.008 0.027" size="0.018 0.008 0.027" '
        'rgba="0.15 0.15 0.15 1" friction="1.5 0.02 0.002" condim="6" class="robot_col" mass="0.05"/>'
    )
    return f"""
<body name="hand" pos="{pos}" quat="{quat}" gravcomp="1">
  <geom name="palm" type="box" pos="0 0 0.028" size="0.025 0.09 0.028" rgba="0.92 0.92 0.92 1" class="robot_col"
    mass="0.6"/>
  <site name="{EE_SITE}" pos="0 0 {EE_OFFSET}" size="0.006" rgba="1 0.3 0.3 0.6" group="4"/>
  {camera}
  <body name="finger_left_body" pos="0 0 0.0584" gravcomp="1">
    {finger.format(name="finger_left", fmax=FINGER_MAX)}
  </body>
  <body name="finger_right_body" pos="0 0 0.0584" quat="0 0 0 1" gravcomp="1">
    {finger.format(name="finger_right", fmax=FINGER_MAX)}
  </body>
</body>"""


# Both fingers move together: a tendon averages them for the one gripper servo, an equality keeps
# them symmetric.
GRIPPER_COUPLING = """
<tendon><fixed name="gripper">
  <joint joint="finger_left" coef="0.5"/><joint joint="finger_right" coef="0.5"/>
</fixed></tendon>
<equality><joint joint1="finger_left" joint2="finger_right" solimp="0.95 0.99 0.001" solref="0.005 1"/></equality>"""


def gripper_actuator_xml() -> str:
    """The gripper servo: ctrl is the opening per finger, 0 (closed) to FINGER_MAX (open)."""
    return (
        f'<position name="{GRIPPER_ACTUATOR}" tendon="gripper" kp="600" kv="15" ctrlrange="0 {FINGER_MAX}" '
        'forcerange="-40 40"/>'
    )
