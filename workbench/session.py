"""The one simulated scene every browser tab looks at: simulator, teleop target, recorder, control loop.

Nothing here knows about viser: the panels call these methods and subscribe to its events (a step,
a scene change, a policy taking or giving back the arm, a recording started), so the logic is
testable without a server, and one panel reaches another only through the session: Take over clears
the driver and starts a recording here, and the Teleop and Record panels, told of it, show the gizmo
and the recording. Every method takes the session's lock; the control loop holds it for one step
(IK, physics, two camera renders, the frame written), so GUI callbacks from viser's
thread pool never see a half-stepped simulator.

An *autopilot* (the Run policy panel's agent) may replace the gizmo as the action source:
``set_driver(act)`` makes every step execute ``act(observation)``; meanwhile the teleop target follows
the arm, so that ``clear_driver`` (Stop, Take over) hands the gizmo over exactly where the arm is.

The cameras render only inside :meth:`Session.step`, and a replaced simulator's renderer is closed
there too: an EGL context belongs to the thread it was made current on, so everything that touches
the renderer runs on the thread that steps (the control loop's, or a test's own).
"""

from __future__ import annotations

import secrets
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace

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
        self.driver_listeners: list[Callable[[bool], None]] = []  # an autopilot took (True) or gave back the arm
        self.recording_listeners: list[Callable[[str, Label], None]] = []  # a recording started: its id, label
        self.paused = False  # a replay is showing: the live scene holds still
        self.env = self._make_env(config.variant)
        self._retired: list[TabletopEnv] = []  # replaced by a variant change; closed by the next step
        self.seed = 0
        # The teleop target is one tuple, replaced whole: the gizmo callback runs on viser's event
        # loop and must not wait for a control step's lock; the step reads it once.
        self.target: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        self.gripper = 1.0
        self.driver: Callable[[Observation], np.ndarray] | None = None  # an autopilot instead of the gizmo
        self.obs = self._reset(config.seed)

    def _make_env(self, variant: str) -> TabletopEnv:
        cfg = self.config
        env_config = EnvConfig(
            variant=get_variant(variant).name, image_size=cfg.image_size, control_hz=cfg.control_hz, render=False
        )
        return TabletopEnv(env_config)

    def _reset(self, seed: int | None) -> Observation:
        self.seed = secrets.randbelow(1_000_000) if seed is None else seed
        obs = self.env.reset(self.seed)
        self.target, self.gripper = (obs.ee_pos.copy(), obs.ee_quat.copy()), 1.0
        return obs

    @property
    def variant(self) -> str:
        return self.env.variant.name

    # ------------------------------------------------------------------ operator commands
    def reset(self, seed: int | None = None) -> None:
        """A new random start (or the given seed); refused while recording or replaying."""
        with self.lock:
            self._refuse_while_busy("reset the scene")
            self.obs = self._reset(seed)
            self._scene_changed()

    def set_variant(self, variant: str) -> None:
        """A different scene variant (a new MuJoCo model), reset with a new seed."""
        with self.lock:
            name = get_variant(variant).name
            if name == self.variant:
                return
            self._refuse_while_busy("change the scene variant")
            self._retired.append(self.env)
            self.env = self._make_env(name)
            self.obs = self._reset(None)
            self._scene_changed()

    def set_target(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """The absolute EE target (world frame; quaternion w x y z) the arm moves towards."""
        self.target = (np.array(pos, dtype=float), np.array(quat, dtype=float))

    def set_gripper(self, open_: bool) -> None:
        self.gripper = 1.0 if open_ else 0.0

    def set_driver(self, act: Callable[[Observation], np.ndarray]) -> None:
        """Let ``act(observation) -> action`` drive from the next step on (refused while recording or
        replaying: a recorded episode's actions must come from the gizmo)."""
        with self.lock:
            self._refuse_while_busy("run a policy")
            self.driver = act
            self._driver_changed()

    def clear_driver(self) -> None:
        """Back to the gizmo, whose target and gripper command are the arm's now (they followed the autopilot)."""
        with self.lock:
            self.driver = None
            self._driver_changed()

    def _driver_changed(self) -> None:
        for listener in self.driver_listeners:
            listener(self.driver is not None)

    def _refuse_while_busy(self, what: str) -> None:
        if self.driver is not None:
            raise RuntimeError(f"cannot {what} while a policy drives: stop it or take over first")
        if self.recorder.active:
            raise RuntimeError(f"cannot {what} while recording: save or discard the episode first")
        if self.paused:
            raise RuntimeError(f"cannot {what} while replaying an episode: go back to live first")

    def _scene_changed(self) -> None:
        for listener in self.scene_listeners:
            listener(self.env)

    # ------------------------------------------------------------------ recording
    def start_recording(self, label: Label) -> str:
        with self.lock:
            if self.paused:
                raise RuntimeError("cannot record while replaying an episode: go back to live first")
            if self.driver is not None:
                raise RuntimeError("cannot record while a policy drives: press Take over to record a correction")
            episode = self.recorder.start(label, self.variant, self.seed, self.env.world_state())
            for listener in self.recording_listeners:
                listener(episode, label)
            return episode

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
            while self._retired:
                self._retired.pop().close()
            if not self.obs.images:  # nothing rendered since a reset
                self.obs = replace(self.obs, images=self.env.render())
            if self.driver is not None:
                action = self.driver(self.obs)
            else:
                pos, rot = self.env.ee_pose()
                target_pos, target_quat = self.target
                action = teleop_action(pos, rot, target_pos, target_quat, self.gripper)
            if self.recorder.active:
                self.recorder.add(self.obs, action)
            obs = self.env.step(action)
            self.obs = replace(obs, images=self.env.render())
            if self.driver is not None:  # the gizmo's target follows, so a take-over starts where the arm is
                self.target, self.gripper = (obs.ee_pos.copy(), obs.ee_quat.copy()), float(action[6] >= 0.5)
            data = self.env.data
            event = StepEvent(self.obs, data.xpos.copy(), data.xquat.copy(), self.env.light_on, started)
            for listener in self.step_listeners:
                listener(event)
            return event

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Achieved EE position and quaternion (w x y z)."""
        with self.lock:
            pos, rot = self.env.ee_pose()
            return pos, mat_to_quat(rot)

    def close(self) -> None:
        """Close the renderers: call it on the thread that stepped (the control loop does)."""
        with self.lock:
            for env in [*self._retired, self.env]:
                env.close()
            self._retired.clear()


class ControlLoop:
    """Steps the session at the control rate on its own thread, whether or not anything moves:
    recording samples the controller at its rate, and the physics (a falling block, a door still
    sliding) goes on between gizmo drags."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="workbench-control", daemon=True)
        self.step_seconds: list[float] = []  # wall time of recent steps (a bounded window)
        self.failure_listeners: list[Callable[[BaseException], None]] = []

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        dt = 1.0 / self.session.config.control_hz
        due = time.monotonic()
        try:
            while not self._stop.is_set():
                t0 = time.monotonic()
                self.session.step()
                self.step_seconds = [*self.step_seconds[-199:], time.monotonic() - t0]
                due += dt
                if time.monotonic() > due + dt:  # fell more than a step behind: do not try to catch up
                    due = time.monotonic()
                self._stop.wait(max(0.0, due - time.monotonic()))
        except Exception as e:  # a broken simulator must not die silently behind a live page
            traceback.print_exc()
            for listener in self.failure_listeners:
                listener(e)
        finally:
            self.session.close()  # the renderers were made on this thread

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
