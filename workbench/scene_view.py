"""The MuJoCo scene mirrored into viser's 3D view (mjviser's ``ViserMujocoScene``), smoothly.

The controller runs at 10 Hz, so pushing the pose after each control step would show the arm
jumping ten times a second. A control step simulates the *next* 100 ms in a few milliseconds, so
its end state belongs on screen 100 ms after the step began: the mirror moves every body from where
it is displayed towards the step's end state over one control period, on its own thread at
``scene_hz`` (50 Hz by default), with positions interpolated linearly and orientations by
normalised quaternion interpolation. The display is therefore in real time, not a step late, and
the motion inside a step (a smooth joint-space servo) is close to a straight line anyway. Nothing is
pushed while the scene holds still.

Bodies are drawn in world coordinates (mjviser's camera tracking is off) so the gizmo's pose, the
simulator's and the view's agree. The view is built from a copy of the model carrying the colours
the cameras show (``scene_colors``: the variant's table, the lamp's state). Geometry colours are
baked into the meshes, so when the lamp switches the copy's colours are synced and the visual
handles rebuilt (rare; ~0.13 s, on the mirror's thread).
"""

from __future__ import annotations

import threading
import time
from collections import deque

import mujoco
import numpy as np
import viser
from mjviser import ViserMujocoScene

from workbench.scene_colors import sync_colors, view_model


def quats_to_mats(q: np.ndarray) -> np.ndarray:
    """(N, 4) w x y z unit quaternions -> (N, 3, 3) rotation matrices."""
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def interpolate(
    a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray], t: float
) -> tuple[np.ndarray, np.ndarray]:
    """Body poses (xpos, xquat) a fraction ``t`` of the way from ``a`` to ``b``."""
    qa, qb = a[1], b[1]
    qb = np.where((np.sum(qa * qb, axis=1) < 0)[:, None], -qb, qb)  # the short way round
    q = (1 - t) * qa + t * qb
    return (1 - t) * a[0] + t * b[0], q / np.linalg.norm(q, axis=1, keepdims=True)


class SceneMirror:
    def __init__(self, server: viser.ViserServer, control_hz: float, scene_hz: float) -> None:
        self.server = server
        self.step_s = 1.0 / control_hz
        self.period_s = 1.0 / scene_hz
        self.scene: ViserMujocoScene | None = None
        self.model: mujoco.MjModel | None = None  # the simulator's
        self._view: mujoco.MjModel | None = None  # the copy the 3D view is built from
        self._lock = threading.Lock()
        # Held while the scene's handles are rebuilt (the lamp) or replaced (a variant): a rebuild on
        # the mirror's thread must never touch handles a variant change has just removed.
        self._scene_lock = threading.Lock()
        self._shown: tuple[np.ndarray, np.ndarray] | None = None  # poses last pushed
        self._from: tuple[np.ndarray, np.ndarray] | None = None
        self._to: tuple[np.ndarray, np.ndarray] | None = None
        self._t0 = 0.0
        self._light_on: bool | None = None
        self._rebuild = False  # the lamp switched: its colour is baked into the meshes
        self.push_times: deque[float] = deque(maxlen=2000)  # monotonic time of each push, for measuring
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="workbench-scene", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def set_model(self, model: mujoco.MjModel, data: mujoco.MjData, light_on: bool) -> None:
        """(Re)build the 3D scene for a model (on start and on a variant change) and show ``data``."""
        with self._scene_lock, self._lock:
            if model is not self.model:
                self.server.scene.reset()  # the old variant's bodies; the gizmo is re-added by its owner
                self._view = view_model(model)
                self.scene = ViserMujocoScene(self.server, self._view, num_envs=1)
                self.scene.camera_tracking_enabled = False
                self.model = model
            elif light_on != self._light_on:
                self._rebuild = True  # a reset of the same scene switched the lamp
            self._light_on = light_on
            poses = (data.xpos.copy(), data.xquat.copy())
            self._from = self._to = poses
            self._push(poses)

    def on_step(self, xpos: np.ndarray, xquat: np.ndarray, light_on: bool, started: float) -> None:
        """A control step began at ``started`` and ends in these poses: glide there over one step."""
        with self._lock:
            if light_on != self._light_on:
                self._light_on = light_on
                self._rebuild = True  # done by the mirror's thread: ~0.13 s a control step need not wait
            self._from = self._shown or (xpos, xquat)
            self._to = (xpos, xquat)
            self._t0 = started

    def show(self, xpos: np.ndarray, xquat: np.ndarray) -> None:
        """Show these poses now, without gliding (replay frames, a reset)."""
        with self._lock:
            self._from = self._to = (xpos, xquat)
            self._push(self._to)

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            if self._rebuild:
                with self._scene_lock:  # not under _lock: ~0.13 s that a control step need not wait
                    self._rebuild = False
                    if self.scene is not None and self._view is not None and self.model is not None:
                        sync_colors(self._view, self.model)
                        self.scene.rebuild_visual_handles()
            with self._lock:
                if self._to is None or self._from is None:
                    continue
                t = min(1.0, (time.monotonic() - self._t0) / self.step_s)
                poses = self._to if t >= 1.0 else interpolate(self._from, self._to, t)
                if self._shown is not None and _same(self._shown, poses):
                    continue
                self._push(poses)

    def _push(self, poses: tuple[np.ndarray, np.ndarray]) -> None:
        assert self.scene is not None
        self.scene.update_from_arrays(poses[0][None], quats_to_mats(poses[1])[None])
        self._shown = poses
        self.push_times.append(time.monotonic())

    def pushed_position(self, body: int) -> np.ndarray | None:
        """Where the view shows a body right now (None before the first push)."""
        with self._lock:
            return None if self._shown is None else self._shown[0][body].copy()


def _same(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    return bool(np.max(np.abs(a[0] - b[0])) < 1e-6 and np.max(np.abs(a[1] - b[1])) < 1e-6)
