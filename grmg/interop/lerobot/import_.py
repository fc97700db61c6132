"""Turning the episodes of a LeRobotDataset v3.0 folder into MCAP episodes of a recordings folder.

What an episode becomes depends on what the dataset has, decided once for the whole folder:

- **arm** (``full`` with text, ``no_text`` without): the action has our 7 dimensions, the state is
  our 15-D state (``observation.state``, names ours when it has names) and there is a wrist camera
  (``observation.images.wrist``). That is what our own export writes, so a round trip gives the
  same episodes back, and the only case where the policy could learn from the actions: the episode
  format puts ``/state`` and a real wrist view beside every ``/action``.
- **video** (``no_action``, black wrist frames, as ``grmg data import-video``): anything else with
  a task text. Frames and text are what the goal generator and the policy's video stage learn
  from. An episode with neither usable actions nor text is left out (counted).

The static camera is ``observation.images.static`` when the dataset has one, else its first video
feature. Frames are centre-cropped to a square and resized to ``image_size`` like imported videos.
Task strings ``""`` and ``NO_TEXT_TASK`` mean "no instruction". Each episode is written through
``EpisodeWriter`` (a killed import leaves the episodes finished so far, each complete, and a
partial the next open of the folder recovers); the folder is checked whole before the first one.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grmg.episodes import EpisodeMeta, EpisodeWriter, new_episode_id, validate_label
from grmg.episodes.channels import ACTION_DIM, STORED_STATE_DIM
from grmg.episodes.schema import EMBODIMENTS
from grmg.episodes.video import VideoFrame, square
from grmg.interop.lerobot import layout
from grmg.interop.lerobot.dataset import LeRobotFolder, LeRobotFormatError
from grmg.interop.lerobot.video import VideoFile


@dataclass(frozen=True)
class ImportConfig:
    source: Path
    out: Path
    image_size: int = 128  # our cameras' default size
    tolerance_s: float = 1e-4  # how far a video frame's time may be from its row's (LeRobot's default)


@dataclass
class ImportReport:
    kind: str  # "arm" or "video": what the dataset's episodes became
    why: str  # the reason for that kind, for the command's summary
    paths: list[Path] = field(default_factory=list)
    annotations: Counter = field(default_factory=Counter)
    left_out: Counter = field(default_factory=Counter)  # reason -> episodes
    notes: Counter = field(default_factory=Counter)  # things done to kept episodes -> episodes
    wall_s: float = 0.0


@dataclass(frozen=True)
class ArmFrame:
    """One step of an arm episode, shaped as the episode writer reads an observation."""

    images: dict[str, np.ndarray]
    ee_pos: np.ndarray
    ee_quat: np.ndarray
    gripper: float
    joints: np.ndarray

    @classmethod
    def from_state(cls, images: dict[str, np.ndarray], state: np.ndarray) -> ArmFrame:
        return cls(images, state[0:3], state[3:7], float(state[7]), state[8:15])


def _kind(folder: LeRobotFolder) -> tuple[str, str]:
    """("arm" | "video", why) from the folder's features."""
    action, state = folder.features.get(layout.ACTION), folder.features.get(layout.STATE)
    if action is None or action.shape != (ACTION_DIM,):
        got = "no action" if action is None else f"action shape {list(action.shape)}"
        return "video", f"{got}, not [{ACTION_DIM}]"
    if state is None or state.shape != (STORED_STATE_DIM,) or state.names not in (None, layout.STATE_NAMES):
        got = "no observation.state" if state is None else f"observation.state {list(state.shape)} {state.names}"
        return "video", f"{got}, not our {STORED_STATE_DIM}-D state"
    if layout.CAMERA_KEY["wrist"] not in folder.video_keys:
        return "video", f"no {layout.CAMERA_KEY['wrist']} camera"
    return "arm", f"{ACTION_DIM}-D action, our {STORED_STATE_DIM}-D state and a wrist camera"


def _text(folder: LeRobotFolder, task_index: int) -> str:
    if task_index not in folder.tasks:
        raise LeRobotFormatError(folder.root / layout.TASKS_PATH, f"no task_index {task_index}")
    task = folder.tasks[task_index].strip()
    if task in ("", layout.NO_TEXT_TASK):
        return ""
    try:
        return validate_label(task)
    except ValueError as e:
        raise LeRobotFormatError(folder.root / layout.TASKS_PATH, f"task_index {task_index}: {e}") from None


def _meta(ep: dict, kind: str, text: str, hz: float) -> EpisodeMeta:
    """Our metadata for one episode; the ``grmg/...`` columns of our own exports fill in the rest."""

    def column(name: str) -> str:
        value = ep.get(layout.GRMG_PREFIX + name)
        return value if isinstance(value, str) else ""

    seed, success = column("seed"), column("success")
    embodiment = column("embodiment")
    if kind == "video":
        annotation, embodiment = "no_action", "video"
    else:
        annotation = "full" if text else "no_text"
        embodiment = embodiment if embodiment in EMBODIMENTS and embodiment != "video" else "arm"
    return EpisodeMeta(
        id=new_episode_id(),
        annotation=annotation,
        embodiment=embodiment,
        source="import",
        control_hz=hz,
        instruction=text,
        task=column("task"),
        variant=column("variant"),
        seed=int(seed) if seed.lstrip("-").isdigit() else None,
        success={"true": True, "false": False}.get(success),
    )


class _Frames:
    """Decoded frames of one camera for one episode, checked against the rows' timestamps."""

    def __init__(self, folder: LeRobotFolder, videos: dict[Path, VideoFile], tolerance_s: float) -> None:
        self.folder, self.videos, self.tolerance_s = folder, videos, tolerance_s

    def get(self, ep: dict, key: str, timestamps: np.ndarray, size: int) -> list[np.ndarray]:
        path = self.folder.video_path(ep, key)
        if path not in self.videos:
            self.videos[path] = VideoFile(path)
        start, end = self.folder.span(ep, key)
        frames = []
        for i, (t, image) in enumerate(self.videos[path].frames(start, end, self.tolerance_s)):
            want = start + float(timestamps[i]) if i < len(timestamps) else float("nan")
            if not abs(t - want) <= self.tolerance_s:
                raise LeRobotFormatError(
                    path, f"episode {ep['episode_index']} frame {i}: video time {t:.6f} s, its row says {want:.6f} s"
                )
            frames.append(square(image, size))
        if len(frames) != len(timestamps):
            raise LeRobotFormatError(
                path, f"episode {ep['episode_index']}: decoded {len(frames)} frames of {len(timestamps)}"
            )
        return frames


def import_lerobot(config: ImportConfig, progress: bool = False) -> ImportReport:
    """Write every episode of the LeRobot folder ``config.source`` into ``config.out``."""
    started = time.monotonic()
    if isinstance(config.image_size, bool) or not isinstance(config.image_size, int) or config.image_size < 8:
        raise ValueError(f"image_size must be an integer of at least 8 pixels; got {config.image_size!r}")
    folder = LeRobotFolder.open(config.source, config.tolerance_s)
    kind, why = _kind(folder)
    report = ImportReport(kind, why)
    static = layout.CAMERA_KEY["static"] if layout.CAMERA_KEY["static"] in folder.video_keys else folder.video_keys[0]
    videos: dict[Path, VideoFile] = {}
    frames = _Frames(folder, videos, config.tolerance_s)
    try:
        for ep in tqdm(folder.episodes, desc="import lerobot", unit="episode", disable=not progress):
            rows = folder.rows(ep)
            task_indices = np.unique(rows["task_index"])
            if len(task_indices) > 1:
                report.notes["had several tasks; kept the first frame's"] += 1
            text = _text(folder, int(rows["task_index"][0]))
            if kind == "video" and not text:
                report.left_out["no text and no actions we can use"] += 1
                continue
            meta, path = _write(config, folder, ep, rows, kind, text, static, frames)
            report.paths.append(path)
            report.annotations[meta.annotation] += 1
    finally:
        for video in videos.values():
            video.close()
    report.wall_s = time.monotonic() - started
    return report


def _write(
    config: ImportConfig,
    folder: LeRobotFolder,
    ep: dict,
    rows: dict[str, np.ndarray],
    kind: str,
    text: str,
    static: str,
    frames: _Frames,
) -> tuple[EpisodeMeta, Path]:
    timestamps = rows["timestamp"]
    size = config.image_size
    static_frames = frames.get(ep, static, timestamps, size)
    if kind == "arm":
        wrist_frames = frames.get(ep, layout.CAMERA_KEY["wrist"], timestamps, size)
    else:
        wrist_frames = [np.zeros((size, size, 3), np.uint8)] * len(static_frames)
    writer = EpisodeWriter(config.out, _meta(ep, kind, text, folder.fps))
    try:
        for i, (s, w) in enumerate(zip(static_frames, wrist_frames, strict=True)):
            images = {"static": s, "wrist": w}
            if kind == "arm":
                writer.add_frame(ArmFrame.from_state(images, rows[layout.STATE][i]), rows[layout.ACTION][i])
            else:
                writer.add_frame(VideoFrame(images))
    except BaseException:
        writer.discard()
        raise
    path = writer.save(success=writer.meta.success)
    return writer.meta, path
