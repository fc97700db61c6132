"""The one simulated scene every browser tab looks at: simulator, teleop target, recorder, control loop.

Nothing here knows about viser: the panels call these methods and subscribe to two events, so the
logic is testable without a server. Every method takes the session's lock; the control loop holds
it for one step (IK, physics, two camera renders, the frame written), so GUI callbacks from viser's
thread pool never see a half-stepped simulator.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from grmg.sim.env import EnvConfig, Observation, TabletopEnv
from grmg.sim.rotations import mat_to_quat
from grmg.sim.variants import get_variant
from workbench.actions import teleop_action
from workbench.config import WorkbenchConfig
from workbench.labels import Label
from workbench.recording import Recorder, SavedEpisode


@dataclass(frozen=True)
class StepEvent:
    """What the views need after a control step (copies: the simulator moves on)."""

    obs: Observation
    xpos: np.ndarray  # (nbody, 3) body positions
    xquat: np.ndarray  # (nbody, 4) body orientations, w x y z
    light_on: bool
    started: float  # time.monotonic() when the step began: the displayed motion starts here


class Session:
    def __init__(self, config: WorkbenchConfig) -> None:
        self.config = config
        self.lock = threading.RLock()
        self.recorder = Recorder(config.recordings, config.control_hz)
        self.step_listeners: list[Callable[[StepEvent], None]] = []
        self.scene_listeners: list[Callable[[TabletopEnv], None]] = []  # after reset or variant change
        self.paused = False  # a replay is showing: the live scene holds still
        self.env = self._make_env(config.variant)
        self.seed = 0
        self.target_pos = np.zeros(3)
        self.target_quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.gripper = 1.0
        self.obs = self._reset(config.seed)

    def _make_env(self, variant: str) -> TabletopEnv:
        cfg = self.config
        return TabletopEnv(
            EnvConfig(variant=get_variant(variant).name, image_size=cfg.image_size, control_hz=cfg.control_hz)
        )

    def _reset(self, seed: int | None) -> Observation:
        self.seed = secrets.randbelow(1_000_000) if seed is None else seed
        obs = self.env.reset(self.seed)
        self.target_pos, self.target_quat, self.gripper = obs.ee_pos.copy(), obs.ee_quat.copy(), 1.0
        return obs

    @property
    def variant(self) -> str:
        return self.env.variant.name

    # ------------------------------------------------------------------ operator commands
    def reset(self, seed: int | None = None) -> None:
        """A new random start (or the given seed); refused while recording."""
        with self.lock:
            self._refuse_while_recording("reset the scene")
            self.obs = self._reset(seed)
            self._scene_changed()

    def set_variant(self, variant: str) -> None:
        """A different scene variant (a new MuJoCo model), reset with a new seed."""
        with self.lock:
            name = get_variant(variant).name
            if name == self.variant:
                return
            self._refuse_while_recording("change the scene variant")
            self.env.close()
            self.env = self._make_env(name)
            self.obs = self._reset(None)
            self._scene_changed()

    def set_target(self, pos: np.ndarray, quat: np.ndarray) -> None:
        with self.lock:
            self.target_pos, self.target_quat = np.asarray(pos, float).copy(), np.asarray(quat, float).copy()

    def set_gripper(self, open_: bool) -> None:
        with self.lock:
            self.gripper = 1.0 if open_ else 0.0

    def _refuse_while_recording(self, what: str) -> None:
        if self.recorder.active:
            raise RuntimeError(f"cannot {what} while recording: save or discard the episode first")

    def _scene_changed(self) -> None:
        for listener in self.scene_listeners:
            listener(self.env)

    # ------------------------------------------------------------------ recording
    def start_recording(self, label: Label) -> str:
        with self.lock:
            if self.paused:
                raise RuntimeError("cannot record while replaying an episode: go back to live first")
            return self.recorder.start(label, self.variant, self.seed, self.env.world_state())

    def save_recording(self, label: Label, interrupted: bool = False) -> SavedEpisode | None:
        with self.lock:
            return self.recorder.save(label, self.env.world_state(), interrupted)

    def discard_recording(self) -> None:
        with self.lock:
            self.recorder.discard()

    # ------------------------------------------------------------------ the control step
    def step(self) -> StepEvent | None:
        """One control step towards the target (None while paused); records it when recording."""
        with self.lock:
            if self.paused:
                return None
            started = time.monotonic()
            pos, rot = self.env.ee_pose()
            action = teleop_action(pos, rot, self.target_pos, self.target_quat, self.gripper)
            if self.recorder.active:
                self.recorder.add(self.obs, action)
            self.obs = self.env.step(action)
            data = self.env.data
            event = StepEvent(self.obs, data.xpos.copy(), data.xquat.copy(), self.env.light_on, started)
            for listener in self.step_listeners:
                listener(event)
            return event

    def ee_target(self) -> tuple[np.ndarray, np.ndarray]:
        with self.lock:
            return self.target_pos.copy(), self.target_quat.copy()

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Achieved EE position and quaternion (w x y z)."""
        with self.lock:
            pos, rot = self.env.ee_pose()
            return pos, mat_to_quat(rot)

    def close(self) -> None:
        with self.lock:
            self.env.close()


class ControlLoop:
    """Steps the session at the control rate on its own thread, whether or not anything moves:
    recording samples the controller at its rate, and the physics (a falling block, a door still
    sliding) goes on between gizmo drags."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="workbench-control", daemon=True)
        self.step_seconds: list[float] = []  # wall time of recent steps (a bounded window)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        dt = 1.0 / self.session.config.control_hz
        due = time.monotonic()
        while not self._stop.is_set():
            t0 = time.monotonic()
            self.session.step()
            self.step_seconds = [*self.step_seconds[-199:], time.monotonic() - t0]
            due += dt
            if time.monotonic() > due + dt:  # fell more than a step behind: do not try to catch up
                due = time.monotonic()
            self._stop.wait(max(0.0, due - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
