"""The tabletop scene as MJCF, built in code for one variant and one camera size.

Geometry that tasks and the expert reason about (block size, drawer travel, handle offsets) lives
here as named constants, so a predicate and the object it checks can never disagree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grmg.sim.embodiments import embodiment_class
from grmg.sim.gripper import GRIPPER_COUPLING, ROBOT_DEFAULTS
from grmg.sim.variants import Variant

BLOCK_COLORS = ("red", "green", "blue")
BLOCK_RGBA = {"red": "0.85 0.15 0.12 1", "green": "0.15 0.70 0.20 1", "blue": "0.15 0.30 0.85 1"}
BLOCK_HALF = 0.02  # blocks are 4 cm cubes

# Drawer: slides along -x (towards the robot) out of a cabinet whose front face sits at drawer_xy.
DRAWER_TRAVEL = 0.14
DRAWER_DEPTH = 0.16  # interior spans x in [front + 0.01, front + DRAWER_DEPTH - 0.01] (drawer frame)
DRAWER_HALF_WIDTH = 0.09
DRAWER_FLOOR = 0.015  # top of the drawer floor
DRAWER_WALL_TOP = 0.075
HANDLE_OFFSET = 0.05  # handle bar distance in front of the drawer face
HANDLE_Z = 0.062
CABINET_HEIGHT = 0.10

# Sliding door: a panel that slides +-DOOR_TRAVEL along y in front of a shelf.
DOOR_TRAVEL = 0.09
DOOR_HALF_WIDTH = 0.08
DOOR_HEIGHT = 0.08
KNOB_OFFSET = 0.025  # knob centre in front (-x) of the panel
KNOB_HALF = (0.012, 0.01, 0.015)
KNOB_Z = 0.05

# Push button: a cap on a spring; pressing it past BUTTON_PRESS toggles the lamp.
BUTTON_BASE_TOP = 0.03
BUTTON_TRAVEL = 0.016
BUTTON_PRESS = 0.008
BUTTON_RELEASE = 0.004
BUTTON_RADIUS = 0.025
LAMP_OFF_RGBA = np.array([0.35, 0.35, 0.32, 1.0])
LAMP_ON_RGBA = np.array([1.0, 0.92, 0.35, 1.0])

# The end effector's target is clipped to this box (world frame, m): targets beyond it saturate.
WORKSPACE_LOW = np.array([0.22, -0.48, 0.012])
WORKSPACE_HIGH = np.array([0.80, 0.48, 0.45])


@dataclass(frozen=True)
class RenderSettings:
    """Offscreen rendering setup. ``fast`` sizes the buffer to the cameras and turns shadows off,
    which is ~40x faster on software GL than MuJoCo's defaults (640x480 buffer, 4096 shadow map)."""

    image_size: int = 128
    fast: bool = True


STATIC_CAMERA_POS = (1.05, 0.0, 0.8)  # m, world frame: in front of the table, looking down at its middle
STATIC_CAMERA_TARGET = (0.45, 0.0, 0.0)
STATIC_CAMERA_FOVY = 52.0  # degrees; the image is square


def static_camera_axes() -> np.ndarray:
    """(3, 3) the static camera's right, up and forward unit vectors in the world frame: with its
    position and field of view, the ray through any pixel (``grmg.policy.locator`` casts them)."""
    pos, target = np.array(STATIC_CAMERA_POS), np.array(STATIC_CAMERA_TARGET)
    forward = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(right, forward), forward])


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.4f}" for v in values)


def _box(name: str, pos: tuple[float, ...], size: tuple[float, ...], rgba: str, extra: str = "") -> str:
    return f'<geom name="{name}" type="box" pos="{_fmt(*pos)}" size="{_fmt(*size)}" rgba="{rgba}" {extra}/>'


def _cabinet_xml(v: Variant) -> str:
    fx, fy = v.drawer_xy
    depth, hw, wood, dark = DRAWER_DEPTH, DRAWER_HALF_WIDTH, "0.72 0.62 0.48 1", "0.45 0.38 0.30 1"
    shell = "".join(
        (
            _box(
                "cabinet_side_l",
                (depth / 2 + 0.01, hw + 0.012, CABINET_HEIGHT / 2),
                (depth / 2 + 0.01, 0.008, CABINET_HEIGHT / 2),
                wood,
            ),
            _box(
                "cabinet_side_r",
                (depth / 2 + 0.01, -hw - 0.012, CABINET_HEIGHT / 2),
                (depth / 2 + 0.01, 0.008, CABINET_HEIGHT / 2),
                wood,
            ),
            _box("cabinet_back", (depth + 0.015, 0, CABINET_HEIGHT / 2), (0.006, hw + 0.02, CABINET_HEIGHT / 2), wood),
            _box(
                "cabinet_top",
                (depth / 2 + 0.015, 0, CABINET_HEIGHT - 0.006),
                (depth / 2 + 0.006, hw + 0.02, 0.006),
                wood,
            ),
        )
    )
    wall_h = (DRAWER_WALL_TOP - DRAWER_FLOOR) / 2
    wall_z = DRAWER_FLOOR + wall_h
    drawer = "".join(
        (
            _box(
                "drawer_floor",
                (depth / 2, 0, DRAWER_FLOOR / 2 + 0.002),
                (depth / 2, hw, DRAWER_FLOOR / 2 - 0.002),
                dark,
            ),
            _box(
                "drawer_front",
                (0.005, 0, (DRAWER_WALL_TOP + 0.01) / 2 + 0.002),
                (0.005, hw, (DRAWER_WALL_TOP + 0.01) / 2),
                wood,
            ),
            _box("drawer_back", (depth - 0.005, 0, wall_z), (0.005, hw, wall_h), dark),
            _box("drawer_wall_l", (depth / 2, hw - 0.005, wall_z), (depth / 2, 0.005, wall_h), dark),
            _box("drawer_wall_r", (depth / 2, -hw + 0.005, wall_z), (depth / 2, 0.005, wall_h), dark),
            _box("handle_bar", (-HANDLE_OFFSET, 0, HANDLE_Z), (0.007, 0.055, 0.007), "0.2 0.2 0.2 1"),
            _box(
                "handle_post_l",
                (-HANDLE_OFFSET / 2, 0.05, HANDLE_Z),
                (HANDLE_OFFSET / 2, 0.005, 0.006),
                "0.2 0.2 0.2 1",
            ),
            _box(
                "handle_post_r",
                (-HANDLE_OFFSET / 2, -0.05, HANDLE_Z),
                (HANDLE_OFFSET / 2, 0.005, 0.006),
                "0.2 0.2 0.2 1",
            ),
        )
    )
    return f"""
<body name="cabinet" pos="{_fmt(fx, fy, 0)}" childclass="prop">
  {shell}
  <body name="drawer">
    <joint name="drawer" type="slide" axis="1 0 0" range="{-DRAWER_TRAVEL} 0" damping="8" frictionloss="0.6"/>
    {drawer}
  </body>
</body>"""


def _door_xml(v: Variant) -> str:
    dx, dy = v.door_xy
    hw, h = DOOR_HALF_WIDTH, DOOR_HEIGHT
    span = hw * 2 + DOOR_TRAVEL
    shelf = "".join(
        (
            _box("shelf_back", (0.05, 0, 0.04), (0.01, span, 0.04), "0.55 0.55 0.6 1"),
            _box("shelf_rail", (0.0, 0, 0.004), (0.02, span, 0.004), "0.3 0.3 0.33 1"),
        )
    )
    return f"""
<body name="shelf" pos="{_fmt(dx, dy, 0)}" childclass="prop">
  {shelf}
  <body name="door" pos="0 0 0.009">
    <joint name="door" type="slide" axis="0 1 0" range="{-DOOR_TRAVEL} {DOOR_TRAVEL}" damping="8" frictionloss="0.6"/>
    {_box("door_panel", (0, 0, h / 2), (0.008, hw, h / 2), "0.80 0.70 0.30 0.95")}
    {_box("door_knob", (-KNOB_OFFSET, 0, KNOB_Z), KNOB_HALF, "0.2 0.2 0.2 1")}
  </body>
</body>"""


def _button_xml(v: Variant) -> str:
    bx, by = v.button_xy
    lx, ly = v.lamp_xy
    return f"""
<body name="button_base" pos="{_fmt(bx, by, 0)}" childclass="prop">
  {_box("button_base", (0, 0, BUTTON_BASE_TOP / 2), (0.045, 0.045, BUTTON_BASE_TOP / 2), "0.25 0.25 0.28 1")}
  <body name="button" pos="0 0 {BUTTON_BASE_TOP}">
    <joint name="button" type="slide" axis="0 0 1" range="{-BUTTON_TRAVEL} 0"
      stiffness="300" springref="0.01" damping="3"/>
    <geom name="button_cap" type="cylinder" pos="0 0 0.008" size="{BUTTON_RADIUS} 0.008" rgba="0.85 0.1 0.1 1"
      contype="0" conaffinity="2"/>
  </body>
</body>
<body name="lamp" pos="{_fmt(lx, ly, 0)}" childclass="prop">
  <geom name="lamp_post" type="cylinder" pos="0 0 0.06" size="0.01 0.06" rgba="0.3 0.3 0.3 1"/>
  <geom name="lamp_bulb" type="sphere" pos="0 0 0.14" size="0.035" material="lamp" rgba="{_fmt(*LAMP_OFF_RGBA)}"/>
</body>"""


def _blocks_xml() -> str:
    bodies = []
    for i, color in enumerate(BLOCK_COLORS):
        bodies.append(
            f'<body name="block_{color}" pos="0.45 {0.08 * (i - 1):.3f} {BLOCK_HALF}">'
            f'<freejoint name="block_{color}"/>'
            f'<geom name="block_{color}" type="box" size="{BLOCK_HALF} {BLOCK_HALF} {BLOCK_HALF}" '
            f'rgba="{BLOCK_RGBA[color]}" mass="0.05" friction="1.0 0.02 0.002" condim="4" class="prop"/>'
            "</body>"
        )
    return "".join(bodies)


def scene_xml(variant: Variant, render: RenderSettings = RenderSettings(), embodiment: str = "arm") -> str:
    """Complete MJCF of the scene for ``variant`` with the ``embodiment``'s robot in it."""
    robot = embodiment_class(embodiment)
    size = render.image_size
    visual = (
        f'<global offwidth="{size}" offheight="{size}"/><quality shadowsize="0"/>'
        if render.fast
        else '<global offwidth="640" offheight="480"/><quality shadowsize="4096"/>'
    )
    cam_xy = " ".join(f"{v:.5f}" for v in static_camera_axes()[:2].ravel())
    return f"""
<mujoco model="grmg_tabletop_{variant.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>{visual}<headlight ambient="0.35 0.35 0.35" diffuse="0.3 0.3 0.3"/></visual>
  <default>
    {ROBOT_DEFAULTS}
    <default class="prop"><geom contype="1" conaffinity="3" friction="0.8 0.02 0.002"/></default>
  </default>
  <asset>
    <texture name="table" type="2d" builtin="{variant.table_texture}" width="256" height="256"
      rgb1="{_fmt(*variant.table_rgb1)}" rgb2="{_fmt(*variant.table_rgb2)}"/>
    <material name="table" texture="table" texrepeat="6 6"/>
    <material name="lamp" emission="0"/>
  </asset>
  <worldbody>
    <light name="key" pos="{_fmt(*variant.light_pos)}" dir="{_fmt(*(-np.array(variant.light_pos) + [0.45, 0, 0]))}"
      diffuse="{_fmt(*variant.light_rgb)}" directional="true" castshadow="{str(not render.fast).lower()}"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.1" rgba="0.2 0.2 0.22 1" contype="0" conaffinity="0"/>
    <geom name="table" type="box" pos="0.35 0 -0.025" size="0.6 0.62 0.025" material="table"
      contype="1" conaffinity="3"/>
    <camera name="static" pos="{_fmt(*STATIC_CAMERA_POS)}" xyaxes="{cam_xy}" fovy="{STATIC_CAMERA_FOVY:g}"/>
    {robot.body_xml()}
    {_cabinet_xml(variant)}
    {_door_xml(variant)}
    {_button_xml(variant)}
    {_blocks_xml()}
  </worldbody>
  {GRIPPER_COUPLING}
  {robot.actuators_xml()}
</mujoco>"""
