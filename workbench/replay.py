"""Replaying a saved episode in the 3D view and the camera panels, frame by frame.

An episode stores both camera streams and the robot state (joints, gripper opening) of every step,
but not the poses of the blocks or the furniture. So the camera panels show the recorded frames
exactly, while the 3D view poses the *arm* from the recorded joints and fingers and leaves the rest
of the scene as it was when the replay began. A ``no_action`` (video) episode has no robot state:
only the camera panels replay. While a replay shows, the live scene is paused (nothing can be
recorded); going back to live resumes it where it was.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from grmg.episodes import Episode, read_episode
from grmg.sim.arm import ARM_JOINTS
from grmg.sim.gripper import FINGER_JOINTS
from workbench.cameras import CameraPanel
from workbench.scene_view import SceneMirror
from workbench.session import Session


class ReplayPlayer:
    def __init__(self, session: Session, mirror: SceneMirror, cameras: CameraPanel) -> None:
        self.session = session
        self.mirror = mirror
        self.cameras = cameras
        self.episode: Episode | None = None
        self.frame = 0
        self._data: mujoco.MjData | None = None
        self._lock = threading.RLock()
        self._playing = threading.Event()
        self._stop = threading.Event()
        self.frame_listeners: list[Callable[[int], None]] = []  # called with each played frame's index
        threading.Thread(target=self._run, name="workbench-replay", daemon=True).start()

    @property
    def active(self) -> bool:
        return self.episode is not None

    def load(self, path: Path) -> Episode:
        """Read the episode, pause the live scene and show its first frame."""
        episode = read_episode(path)
        with self.session.lock:
            if self.session.recorder.active:
                raise RuntimeError("cannot replay while recording: save or discard the episode first")
            self.session.paused = True
            env = self.session.env
            self._data = mujoco.MjData(env.model)
            self._data.qpos[:] = env.data.qpos
        with self._lock:
            self.pause()
            self.episode = episode
            self.show(0)
        return episode

    def show(self, frame: int) -> None:
        with self._lock:
            ep = self.episode
            if ep is None:
                return
            k = int(np.clip(frame, 0, len(ep) - 1))
            self.cameras.show({cam: images[k] for cam, images in ep.images.items()})
            if ep.states is not None and self._data is not None:
                self.mirror.show(*self._arm_poses(ep.states[k]))
            self.frame = k  # last: whoever reads it sees the frame on screen

    def _arm_poses(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body poses with the arm set from a recorded state (gripper opening split over both fingers)."""
        model, data = self.session.env.model, self._data
        assert data is not None
        for name, q in zip(ARM_JOINTS, state[8:15], strict=True):
            data.qpos[model.jnt_qposadr[model.joint(name).id]] = q
        for name in FINGER_JOINTS:
            data.qpos[model.jnt_qposadr[model.joint(name).id]] = state[7] / len(FINGER_JOINTS)
        mujoco.mj_kinematics(model, data)
        return data.xpos.copy(), data.xquat.copy()

    def play(self) -> None:
        """Play from the current frame to the end at the recording's control rate."""
        with self._lock:
            if self.episode is None:
                return
            if self.frame >= len(self.episode) - 1:
                self.show(0)
            self._playing.set()

    def pause(self) -> None:
        self._playing.clear()

    @property
    def playing(self) -> bool:
        return self._playing.is_set()

    def _run(self) -> None:
        while not self._stop.is_set():
            if not self._playing.wait(0.2):
                continue
            with self._lock:
                ep = self.episode
                if ep is None or self.frame >= len(ep) - 1:
                    self._playing.clear()
                    continue
                self.show(self.frame + 1)
                frame, period = self.frame, 1.0 / ep.meta.control_hz
            for listener in self.frame_listeners:
                listener(frame)
            self._stop.wait(period)

    def back_to_live(self) -> None:
        """End the replay; the live scene resumes (and the views with it at the next control step)."""
        with self._lock:
            self.pause()
            self.episode = None
        with self.session.lock:
            self.session.paused = False

    def close(self) -> None:
        self._stop.set()
        self.pause()
