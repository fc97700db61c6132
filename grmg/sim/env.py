"""The tabletop environment: reset from a seed, step 7-D EE actions, observe cameras and state.

Action contract (docs/architecture.md, "Actions and observations"):
``[dx, dy, dz, droll, dpitch, dyaw, gripper]`` with the deltas in the *current EE frame* (metres,
radians; rotation delta is ``Rz(yaw) Ry(pitch) Rx(roll)`` applied on the right), gripper 1 = open,
0 = closed. One action is one control step (10 Hz by default); physics runs ``physics_dt`` substeps
underneath.

Embodiments (``EnvConfig.embodiment``, grmg/sim/embodiments.py): ``"arm"`` is the Franka-like arm
driven by mink IK; ``"hand"`` is the same hand floating with no arm (the stand-in for human videos),
driven by servos on the EE pose itself. The API, the action semantics (EE-frame deltas, saturation,
NaN rejection) and the observation layout are the same for both; only ``Observation.joints``
differs: the arm's 7 joint angles, or ``zeros(7)`` for the hand, which has no arm joints.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from grmg.sim.cameras import CAMERAS
from grmg.sim.controller import ControllerConfig
from grmg.sim.embodiments import embodiment_class
from grmg.sim.gripper import EE_SITE, FINGER_JOINTS, FINGER_MAX, GRIPPER_ACTUATOR
from grmg.sim.rotations import euler_to_mat, mat_to_quat, quat_to_mat
from grmg.sim.scene import (
    BLOCK_COLORS,
    BLOCK_HALF,
    BUTTON_PRESS,
    BUTTON_RELEASE,
    DOOR_TRAVEL,
    DRAWER_TRAVEL,
    LAMP_OFF_RGBA,
    LAMP_ON_RGBA,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    RenderSettings,
    scene_xml,
)
from grmg.sim.variants import get_variant
from grmg.sim.world import BlockState, WorldState

MAX_DPOS = 0.05  # m per control step, per axis; larger deltas saturate
MAX_DROT = 0.3  # rad per control step, per axis


@dataclass(frozen=True)
class EnvConfig:
    variant: str = "A"
    image_size: int = 128
    control_hz: float = 10.0
    render: bool = True  # render both cameras into every observation
    fast_render: bool = True
    controller: ControllerConfig = field(default_factory=ControllerConfig)  # the arm's IK
    embodiment: str = "arm"  # "arm" or "hand" (floating gripper, no arm)


@dataclass
class Observation:
    images: dict[str, np.ndarray]  # camera name -> HxWx3 uint8; empty when rendering is off
    ee_pos: np.ndarray  # (3,) world frame
    ee_quat: np.ndarray  # (4,) w, x, y, z
    gripper: float  # opening width, m
    joints: np.ndarray  # (7,) arm joint positions; zeros for the hand embodiment

    def state_vector(self) -> np.ndarray:
        """EE position, EE quaternion, gripper opening, joint positions: 15 floats."""
        return np.concatenate([self.ee_pos, self.ee_quat, [self.gripper], self.joints]).astype(np.float32)


@dataclass
class SimState:
    """Everything needed to restore the simulator exactly (physics plus the lamp's latch)."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    act: np.ndarray
    time: float
    light_on: bool
    button_latched: bool


def validate_action(action: np.ndarray | list[float]) -> np.ndarray:
    a = np.asarray(action, dtype=float)
    if a.shape != (7,):
        raise ValueError(f"action must have 7 values [dx, dy, dz, droll, dpitch, dyaw, gripper]; got shape {a.shape}")
    bad = [i for i in range(7) if not np.isfinite(a[i])]
    if bad:
        raise ValueError(f"action has non-finite values at index {bad}: {a.tolist()}")
    return a


class TabletopEnv:
    def __init__(self, config: EnvConfig = EnvConfig()) -> None:
        self.config = config
        self.variant = get_variant(config.variant)
        robot = embodiment_class(config.embodiment)
        xml = scene_xml(self.variant, RenderSettings(config.image_size, config.fast_render), config.embodiment)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.control_dt = 1.0 / config.control_hz
        self.n_substeps = max(1, round(self.control_dt / self.model.opt.timestep))
        self.robot = robot(self.model, self.control_dt, config.controller)
        self._renderer: mujoco.Renderer | None = None
        self.light_on = False
        self._button_latched = False
        m = self.model
        self._gripper_ctrl = m.actuator(GRIPPER_ACTUATOR).id
        self._finger_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in FINGER_JOINTS])
        self._ee_site = m.site(EE_SITE).id
        self._block_qpos = {c: m.jnt_qposadr[m.joint(f"block_{c}").id] for c in BLOCK_COLORS}
        self._block_geom = {m.geom(f"block_{c}").id: c for c in BLOCK_COLORS}
        self._finger_geoms = (m.geom("finger_left_pad").id, m.geom("finger_right_pad").id)
        self._drawer_qpos = m.jnt_qposadr[m.joint("drawer").id]
        self._door_qpos = m.jnt_qposadr[m.joint("door").id]
        self._button_qpos = m.jnt_qposadr[m.joint("button").id]
        self._lamp_geom = m.geom("lamp_bulb").id
        self._lamp_mat = m.material("lamp").id
        self.steps = 0

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None) -> Observation:
        """Random but seed-deterministic start: drawer open or closed, door left or right, lamp on
        or off, blocks scattered in the variant's start region, robot near home. The same seed gives
        the same scene for every embodiment."""
        rng = np.random.default_rng(seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.robot.reset(d, rng.uniform(-0.05, 0.05, size=7))
        d.qpos[self._finger_qpos] = FINGER_MAX
        d.qpos[self._drawer_qpos] = -DRAWER_TRAVEL if rng.random() < 0.5 else 0.0
        d.qpos[self._door_qpos] = DOOR_TRAVEL if rng.random() < 0.5 else -DOOR_TRAVEL
        (x0, x1), (y0, y1) = self.variant.block_region
        placed: list[np.ndarray] = []
        for color in BLOCK_COLORS:
            for _ in range(1000):
                xy = rng.uniform([x0, y0], [x1, y1])
                if all(np.linalg.norm(xy - p) > 0.075 for p in placed):
                    break
            placed.append(xy)
            yaw = rng.uniform(-0.35, 0.35)
            adr = self._block_qpos[color]
            d.qpos[adr : adr + 3] = [xy[0], xy[1], BLOCK_HALF]
            d.qpos[adr + 3 : adr + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        d.ctrl[self._gripper_ctrl] = FINGER_MAX
        self._set_light(bool(rng.random() < 0.5))
        self._button_latched = False
        mujoco.mj_forward(m, d)
        for _ in range(25):  # let contacts settle before the first observation
            mujoco.mj_step(m, d)
        self.steps = 0
        return self.observe()

    # ------------------------------------------------------------------ acting
    def step(self, action: np.ndarray | list[float]) -> Observation:
        """Apply one 7-D delta action. Raises ValueError (simulator untouched) on bad input."""
        a = validate_action(action)
        pos, rot = self.ee_pose()
        dpos = np.clip(a[:3], -MAX_DPOS, MAX_DPOS)
        drot = np.clip(a[3:6], -MAX_DROT, MAX_DROT)
        return self._drive(pos + rot @ dpos, rot @ euler_to_mat(drot), float(a[6]))

    def move_ee_to(self, pos: np.ndarray, quat: np.ndarray, gripper: float) -> Observation:
        """Absolute EE target (teleop): moves as far towards it as one control step allows."""
        target = np.asarray(pos, dtype=float)
        q = np.asarray(quat, dtype=float)
        if target.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(target)) and np.all(np.isfinite(q))):
            raise ValueError(f"EE target needs a finite position (3) and quaternion (4); got {pos!r}, {quat!r}")
        if not np.isfinite(gripper):
            raise ValueError(f"gripper command must be finite; got {gripper!r}")
        return self._drive(target, quat_to_mat(q), float(gripper))

    def _drive(self, target_pos: np.ndarray, target_rot: np.ndarray, gripper: float) -> Observation:
        m, d = self.model, self.data
        target_pos = np.clip(target_pos, WORKSPACE_LOW, WORKSPACE_HIGH)
        self.robot.command(d, target_pos, target_rot)
        d.ctrl[self._gripper_ctrl] = float(np.clip(gripper, 0.0, 1.0)) * FINGER_MAX
        for _ in range(self.n_substeps):
            mujoco.mj_step(m, d)
            self._update_button()
        self.steps += 1
        return self.observe()

    def _update_button(self) -> None:
        """The button is a latch: crossing the press depth toggles the lamp once; it re-arms when
        the cap springs back above the release depth."""
        depth = -self.data.qpos[self._button_qpos]
        if not self._button_latched and depth > BUTTON_PRESS:
            self._button_latched = True
            self._set_light(not self.light_on)
        elif self._button_latched and depth < BUTTON_RELEASE:
            self._button_latched = False

    def _set_light(self, on: bool) -> None:
        self.light_on = on
        self.model.geom_rgba[self._lamp_geom] = LAMP_ON_RGBA if on else LAMP_OFF_RGBA
        self.model.mat_emission[self._lamp_mat] = 1.0 if on else 0.0

    # ------------------------------------------------------------------ reading
    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        d = self.data
        return d.site_xpos[self._ee_site].copy(), d.site_xmat[self._ee_site].reshape(3, 3).copy()

    def gripper_width(self) -> float:
        return float(self.data.qpos[self._finger_qpos].sum())

    def observe(self, render: bool | None = None) -> Observation:
        pos, rot = self.ee_pose()
        images = self.render() if (self.config.render if render is None else render) else {}
        return Observation(
            images=images,
            ee_pos=pos,
            ee_quat=mat_to_quat(rot),
            gripper=self.gripper_width(),
            joints=self.robot.joints(self.data),
        )

    def render(self, cameras: tuple[str, ...] = CAMERAS) -> dict[str, np.ndarray]:
        if self._renderer is None:
            size = self.config.image_size
            self._renderer = mujoco.Renderer(self.model, size, size)
        out = {}
        for cam in cameras:
            self._renderer.update_scene(self.data, camera=cam)
            out[cam] = self._renderer.render().copy()
        return out

    def world_state(self) -> WorldState:
        d = self.data
        touching: dict[str, set[int]] = {c: set() for c in BLOCK_COLORS}
        for i in range(d.ncon):
            g1, g2 = d.contact.geom1[i], d.contact.geom2[i]
            for block_geom, other in ((g1, g2), (g2, g1)):
                if block_geom in self._block_geom and other in self._finger_geoms:
                    touching[self._block_geom[block_geom]].add(other)
        blocks = {}
        for color in BLOCK_COLORS:
            adr = self._block_qpos[color]
            blocks[color] = BlockState(
                pos=d.qpos[adr : adr + 3].copy(),
                quat=d.qpos[adr + 3 : adr + 7].copy(),
                held=len(touching[color]) == 2,
            )
        return WorldState(
            variant=self.variant.name,
            blocks=blocks,
            drawer=float(d.qpos[self._drawer_qpos]),
            door=float(d.qpos[self._door_qpos]),
            button=float(d.qpos[self._button_qpos]),
            light_on=self.light_on,
            ee_pos=self.ee_pose()[0],
            gripper=self.gripper_width(),
        )

    # ------------------------------------------------------------------ save / restore
    def get_state(self) -> SimState:
        d = self.data
        return SimState(
            d.qpos.copy(),
            d.qvel.copy(),
            d.ctrl.copy(),
            d.act.copy(),
            float(d.time),
            self.light_on,
            self._button_latched,
        )

    def set_state(self, state: SimState) -> None:
        d = self.data
        d.qpos[:], d.qvel[:], d.ctrl[:] = state.qpos, state.qvel, state.ctrl
        d.act[:] = state.act
        d.time = state.time
        self._set_light(state.light_on)
        self._button_latched = state.button_latched
        mujoco.mj_forward(self.model, d)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
