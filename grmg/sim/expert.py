"""The scripted expert: one motion script per task, acting only through the 7-D action.

Scripts read privileged state (object poses) to plan, as scripted demonstrators do, but they move
the arm exclusively through :meth:`TabletopEnv.step`, so their demonstrations are exactly what a
learned policy can reproduce. Every script draws its speed, approach height, small offsets and
pauses from an RNG, so demonstrations of the same task vary.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from grmg.sim.ee_delta import ee_delta
from grmg.sim.env import TabletopEnv
from grmg.sim.rotations import quat_to_mat, rot_z, wrap_angle, yaw_of
from grmg.sim.scene import (
    BLOCK_HALF,
    BUTTON_BASE_TOP,
    DOOR_TRAVEL,
    DRAWER_TRAVEL,
    HANDLE_OFFSET,
    KNOB_HALF,
    KNOB_OFFSET,
    KNOB_Z,
)
from grmg.sim.tasks import PUSH_DISTANCE, PUSHER_OFFSET, Task
from grmg.sim.world import drawer_slots, held_block, in_drawer, stacked_pairs

OPEN, CLOSED = 1.0, 0.0
R_DOWN = np.diag([1.0, -1.0, -1.0])  # gripper pointing down, fingers opening along world y
SAFE_Z = 0.14  # travel height: clears the cabinet, the door and a carried block
CARRY_SPEED = 0.025  # m per step with a block in the fingers: faster jerks slide it out of the grasp


@dataclass(frozen=True)
class ExpertStyle:
    """Per-episode randomisation of how the expert moves."""

    speed: float
    approach_z: float
    pause: int
    jitter: float

    @staticmethod
    def sample(rng: np.random.Generator) -> ExpertStyle:
        return ExpertStyle(
            speed=float(rng.uniform(0.025, 0.045)),
            approach_z=float(rng.uniform(SAFE_Z, SAFE_Z + 0.05)),
            pause=int(rng.integers(1, 4)),
            jitter=0.004,
        )


Actions = Iterator[np.ndarray]


class _Motion:
    """Closed-loop point-to-point moves in the world frame, converted to EE-frame deltas."""

    def __init__(self, env: TabletopEnv, rng: np.random.Generator, style: ExpertStyle) -> None:
        self.env, self.rng, self.style = env, rng, style
        self.gripper = OPEN if env.gripper_width() > 0.04 else CLOSED

    def _action(self, target: np.ndarray, yaw: float, speed: float, turn: float = 0.3) -> np.ndarray:
        pos, rot = self.env.ee_pose()
        arm = ee_delta(pos, rot, target, rot_z(yaw) @ R_DOWN, max_step=speed, max_drot=turn)
        return np.concatenate([arm, [self.gripper]])

    def goto(
        self, target, yaw: float, tol: float = 0.004, max_steps: int = 60, speed: float | None = None, turn: float = 0.3
    ) -> Actions:
        target = np.asarray(target, dtype=float)
        speed = speed or self.style.speed
        for _ in range(max_steps):
            pos, rot = self.env.ee_pose()
            yaw_err = abs(wrap_angle(yaw_of(rot @ R_DOWN.T) - yaw))
            if np.linalg.norm(target - pos) < tol and yaw_err < 0.05:
                return
            yield self._action(target, yaw, speed, turn)

    def hold(self, steps: int, yaw: float) -> Actions:
        pos, _ = self.env.ee_pose()
        for _ in range(steps):
            yield self._action(pos, yaw, self.style.speed)

    def set_gripper(self, value: float, yaw: float, steps: int = 4) -> Actions:
        self.gripper = value
        yield from self.hold(steps + self.style.pause, yaw)

    def current_yaw(self) -> float:
        return yaw_of(self.env.ee_pose()[1] @ R_DOWN.T)

    def rise(self, yaw: float | None = None) -> Actions:
        """Straight up to travel height first, so no move drags through an object."""
        pos, _ = self.env.ee_pose()
        yaw = self.current_yaw() if yaw is None else yaw
        if pos[2] < self.style.approach_z - 0.01:
            yield from self.goto([pos[0], pos[1], self.style.approach_z], yaw, tol=0.01)

    def jitter(self) -> np.ndarray:
        return self.rng.uniform(-self.style.jitter, self.style.jitter, size=2)


def _grasp_yaw(quat: np.ndarray) -> float:
    """Gripper yaw that closes the fingers on two faces of a cube, choosing the nearest of the four."""
    yaw = yaw_of(quat_to_mat(quat))
    return wrap_angle((yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4)


SIDE_Y = 0.10  # beyond this |y| the 18 cm hand (long side +-9 cm) would reach the cabinet at |y| ~ 0.2


def _clear_yaw(yaw: float, xy: np.ndarray) -> float:
    """Of ``yaw`` and ``yaw + pi/2`` (same cube grasp), the one whose 18 cm hand stays clear of the
    cabinet and button at the table's sides: fingers open along x near a side, along y elsewhere.
    The opening axis of yaw t is (sin t, -cos t)."""
    along_x = bool(abs(xy[1]) > SIDE_Y)
    options = [wrap_angle(yaw), wrap_angle(yaw + np.pi / 2), wrap_angle(yaw - np.pi / 2)]
    return min(options, key=lambda t: (abs(np.sin(t)) < 0.7 if along_x else abs(np.sin(t)) > 0.7, abs(t)))


def _block(env: TabletopEnv, color: str):
    return env.world_state().blocks[color]


# ---------------------------------------------------------------------------- primitives
def _pick(m: _Motion, color: str) -> Actions:
    """Grasp ``color`` from where it rests and raise it to travel height (skips if already held)."""
    if _block(m.env, color).held:
        return
    yield from m.rise()
    b = _block(m.env, color)
    yaw = _clear_yaw(_grasp_yaw(b.quat), b.pos[:2])
    xy = b.pos[:2] + m.jitter() * 0.5
    m.gripper = OPEN
    yield from m.goto([*xy, m.style.approach_z], yaw, tol=0.008)
    b = _block(m.env, color)
    yield from m.goto([*b.pos[:2], b.pos[2] - 0.007], yaw, tol=0.004)
    yield from m.set_gripper(CLOSED, yaw)
    pos = m.env.ee_pose()[0]
    yield from m.goto([pos[0], pos[1], m.style.approach_z], yaw, tol=0.01, speed=min(m.style.speed, CARRY_SPEED))


def _release_at(m: _Motion, color: str, target: np.ndarray, yaw: float | None = None, opening: float = OPEN) -> Actions:
    """Carry the held block so that its centre ends at ``target``, let go, and rise. The hand first
    turns to ``yaw`` in place (the block turns with it); default: clear of the furniture there."""
    if yaw is None:  # keep the grasp unless the hand would hit the furniture at the target
        current = m.current_yaw()
        yaw = current if abs(target[1]) <= SIDE_Y or abs(np.sin(current)) > 0.7 else _clear_yaw(current, target[:2])
    pos = m.env.ee_pose()[0]
    # turn slowly in place: a fast twist can shake the block loose
    yield from m.goto([pos[0], pos[1], m.style.approach_z], yaw, tol=0.01, turn=0.12)
    offset = m.env.ee_pose()[0] - _block(m.env, color).pos  # where in the fingers the block sits
    above = target + offset
    carry = min(m.style.speed, CARRY_SPEED)
    yield from m.goto([above[0], above[1], m.style.approach_z], yaw, tol=0.006, speed=carry)
    yield from m.goto(above + [0, 0, 0.004], yaw, tol=0.004, speed=carry)
    yield from m.set_gripper(opening, yaw, steps=3)
    yield from m.rise(yaw)


def _push(m: _Motion, color: str, sign: int) -> Actions:
    # displacement counts from where the block was when the task was given, as success does: it
    # may still be sliding from the previous task
    y0 = _block(m.env, color).pos[1]
    yield from m.rise()
    m.gripper = CLOSED
    b = _block(m.env, color)
    yaw = np.pi / 2  # closed fingers present their wide side along the push
    start = b.pos[:2] + [0.0, -sign * PUSHER_OFFSET] + m.jitter()
    yield from m.goto([*start, m.style.approach_z], yaw, tol=0.008)
    yield from m.goto([*start, 0.018], yaw, tol=0.005)
    # closed loop on the block: keep the fingers 1 cm "inside" its current near face until it has
    # travelled the push distance, so its sliding and turning cannot make the push fall short
    speed = min(m.style.speed, 0.03)
    for _ in range(40):
        now = _block(m.env, color).pos
        if (now[1] - y0) * sign >= PUSH_DISTANCE - 0.005:
            break
        yield m._action(np.array([now[0], now[1] - sign * (BLOCK_HALF + 0.01 - 0.01), 0.018]), yaw, speed)
    pos = m.env.ee_pose()[0]
    yield from m.goto([pos[0], pos[1] - sign * 0.02, 0.02], yaw, tol=0.006)
    yield from m.rise(yaw)


def _hook_x(front_x: float, drawer_q: float) -> float:
    """x of the slot between the handle bar and the drawer face, where the closed fingers go, for
    the drawer joint at ``drawer_q``."""
    return front_x + drawer_q - HANDLE_OFFSET / 2 + 0.0035


def _drawer(m: _Motion, opening: bool) -> Actions:
    yield from m.rise()
    m.gripper = CLOSED
    fx, fy = m.env.variant.drawer_xy
    yaw = 0.0
    y = fy + m.jitter()[1] * 2
    x = _hook_x(fx, m.env.world_state().drawer)
    yield from m.goto([x, y, m.style.approach_z], yaw, tol=0.006)
    yield from m.goto([x, y, 0.045], yaw, tol=0.004)
    end_q = -DRAWER_TRAVEL + 0.005 if opening else 0.008
    x_end = _hook_x(fx, end_q)
    yield from m.goto([x_end, y, 0.045], yaw, tol=0.004, max_steps=40, speed=min(m.style.speed, 0.03))
    yield from m.rise(yaw)


def _door(m: _Motion, sign: int) -> Actions:
    yield from m.rise()
    m.gripper = CLOSED
    dx, dy = m.env.variant.door_xy
    yaw = np.pi / 2  # hand's long side along x: clear of the cabinet beside the door
    knob_y = dy + m.env.world_state().door
    x = dx - KNOB_OFFSET + m.jitter()[0]
    y = knob_y - sign * (KNOB_HALF[1] + 0.01 + 0.006)
    yield from m.goto([x, y, m.style.approach_z], yaw, tol=0.006)
    yield from m.goto([x, y, KNOB_Z - 0.004], yaw, tol=0.004)
    travel = sign * (DOOR_TRAVEL - 0.004) - m.env.world_state().door
    yield from m.goto([x, y + travel, KNOB_Z - 0.004], yaw, tol=0.004, speed=min(m.style.speed, 0.03))
    yield from m.goto([x, y + travel - sign * 0.015, KNOB_Z], yaw, tol=0.006)
    yield from m.rise(yaw)


def _press_button(m: _Motion) -> Actions:
    yield from m.rise()
    m.gripper = CLOSED
    bx, by = m.env.variant.button_xy
    yaw = float(m.rng.uniform(-0.4, 0.4))
    xy = np.array([bx, by]) + m.jitter()
    was_on = m.env.light_on
    yield from m.goto([*xy, m.style.approach_z], yaw, tol=0.008)
    yield from m.goto([*xy, BUTTON_BASE_TOP + 0.05], yaw, tol=0.005)
    yield from m.goto([*xy, BUTTON_BASE_TOP + 0.012], yaw, tol=0.003, max_steps=15, speed=0.02)
    for _ in range(6):
        if m.env.light_on != was_on:
            break
        yield from m.hold(1, yaw)
    yield from m.rise(yaw)


def _stack(m: _Motion) -> Actions:
    ws = m.env.world_state()
    held = held_block(ws)
    candidates = [c for c in ws.blocks if c != held and abs(ws.blocks[c].pos[2] - BLOCK_HALF) < 0.008]
    top = held or candidates.pop(int(m.rng.integers(len(candidates))))
    bottom = candidates[int(m.rng.integers(len(candidates)))] if held is None else candidates[0]
    yield from _pick(m, top)
    target = _block(m.env, bottom).pos + [0.0, 0.0, 2 * BLOCK_HALF]
    yield from _release_at(m, top, target)


def _free_spot(env: TabletopEnv, rng: np.random.Generator, avoid: list[np.ndarray]) -> np.ndarray:
    """A random spot in the start region 8 cm from every block in ``avoid``; when the blocks leave no
    such spot, the sampled one farthest from them (a block set down nearer is still set down)."""
    (x0, x1), (y0, y1) = env.variant.block_region
    best, best_clearance = None, -1.0
    for _ in range(200):
        xy = rng.uniform([x0, y0], [x1, y1])
        clearance = min((np.linalg.norm(xy - a[:2]) for a in avoid), default=np.inf)
        if clearance > 0.08:
            return np.array([xy[0], xy[1], BLOCK_HALF])
        if clearance > best_clearance:
            best, best_clearance = xy, clearance
    return np.array([best[0], best[1], BLOCK_HALF])


def _unstack(m: _Motion) -> Actions:
    ws = m.env.world_state()
    pairs = stacked_pairs(ws)
    if not pairs:
        return
    top = pairs[0][0]
    yield from _pick(m, top)
    avoid = [b.pos for c, b in m.env.world_state().blocks.items() if c != top]
    yield from _release_at(m, top, _free_spot(m.env, m.rng, avoid))


def _place_in_drawer(m: _Motion, color: str) -> Actions:
    yield from _pick(m, color)
    ws = m.env.world_state()
    others = [b.pos for c, b in ws.blocks.items() if c != color and in_drawer(ws, c)]
    slots = drawer_slots(ws)
    slot = max(slots, key=lambda p: min((np.linalg.norm(p[:2] - o[:2]) for o in others), default=0.0))
    # fingers open along y (the drawer's width) and only part way, to spare neighbouring blocks
    target = slot + [m.jitter()[0] * 0.5, 0.0, 0.006]
    yield from _release_at(m, color, target, yaw=_grasp_yaw(_block(m.env, color).quat), opening=0.7)


def _lift(m: _Motion, color: str) -> Actions:
    yield from _pick(m, color)
    yield from m.hold(10, m.current_yaw())


def script(task: Task, env: TabletopEnv, rng: np.random.Generator) -> Actions:
    """The expert's actions for ``task`` from the env's current state, one per control step."""
    m = _Motion(env, rng, ExpertStyle.sample(rng))
    name = task.name
    if name.startswith("lift_"):
        yield from _lift(m, task.color)
    elif name.startswith("place_"):
        yield from _place_in_drawer(m, task.color)
    elif name.startswith("push_"):
        yield from _push(m, task.color, task.direction)
    elif name in ("open_drawer", "close_drawer"):
        yield from _drawer(m, opening=name == "open_drawer")
    elif name.startswith("slide_door_"):
        yield from _door(m, task.direction)
    elif name.endswith("_light"):
        yield from _press_button(m)
    elif name == "stack_blocks":
        yield from _stack(m)
    elif name == "unstack_blocks":
        yield from _unstack(m)
    else:
        raise ValueError(f"the expert has no script for task {name!r}")


class ExpertAgent:
    """The expert behind the agent interface of the evaluation harness."""

    name = "expert"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self._actions: Actions | None = None
        self.env: TabletopEnv | None = None

    def start_task(self, task: Task, instruction: str, env: TabletopEnv) -> None:
        self.env = env
        self._actions = script(task, env, self.rng)

    def act(self, obs) -> np.ndarray:
        assert self._actions is not None and self.env is not None, "start_task first"
        action = next(self._actions, None)
        if action is None:  # script finished: hold still
            gripper = 1.0 if self.env.gripper_width() > 0.04 else 0.0
            return np.array([0, 0, 0, 0, 0, 0, gripper], dtype=float)
        return action
