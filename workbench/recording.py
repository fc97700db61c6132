"""One teleop recording at a time: start, a frame per control step, then save or discard.

The label is read when the episode is *saved* (the operator may type it while recording, or only
decide afterwards); the writer's metadata record at the start holds the label as it was then, so a
crash mid-recording still leaves a recoverable partial with a valid record. A task's success
predicate compares the world when Record was pressed with the world at save.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grmg.episodes import EpisodeMeta, EpisodeWriter, new_episode_id
from grmg.sim.env import Observation
from grmg.sim.tasks import TASKS
from grmg.sim.world import WorldState
from workbench.labels import Label


@dataclass(frozen=True)
class SavedEpisode:
    path: Path
    meta: EpisodeMeta
    frames: int


def _meta_fields(label: Label) -> dict[str, str]:
    return {"instruction": label.instruction, "annotation": label.annotation, "task": label.task}


class Recorder:
    """Owns the open :class:`EpisodeWriter`, if any. Not thread-safe: the session's lock guards it."""

    def __init__(self, folder: Path, control_hz: float) -> None:
        self.folder = folder
        self.control_hz = control_hz
        self._writer: EpisodeWriter | None = None
        self._start_world: WorldState | None = None
        self._started = 0.0

    @property
    def active(self) -> bool:
        return self._writer is not None

    @property
    def frames(self) -> int:
        return self._writer.frames if self._writer else 0

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self._started if self._writer else 0.0

    def start(self, label: Label, variant: str, seed: int | None, world: WorldState) -> str:
        """Open ``<folder>/<id>.mcap.partial``; returns the new episode's id."""
        if self._writer is not None:
            raise RuntimeError("already recording: save or discard first")
        meta = EpisodeMeta(
            id=new_episode_id(),
            embodiment="arm",
            source="teleop",
            control_hz=self.control_hz,
            variant=variant,
            seed=seed,
            **_meta_fields(label),
        )
        self._writer = EpisodeWriter(self.folder, meta)
        self._start_world = world
        self._started = time.monotonic()
        return meta.id

    def add(self, obs: Observation, action: np.ndarray) -> None:
        """One control step: the observation and the action executed from it."""
        assert self._writer is not None, "not recording"
        self._writer.add_frame(obs, action)

    def save(self, label: Label, world: WorldState, interrupted: bool = False) -> SavedEpisode | None:
        """Publish ``<id>.mcap`` with the label and, for a task's phrasing, its success; None (and the
        partial removed) when no frame was recorded yet, since an episode needs at least one."""
        writer = self._take()
        if writer.frames == 0:
            writer.discard()
            return None
        success = TASKS[label.task].success(self._start_world, world) if label.task else None
        writer.meta = writer.meta.with_(**_meta_fields(label))
        path = writer.save(success=bool(success) if success is not None else None, interrupted=interrupted)
        return SavedEpisode(path, writer.meta, writer.frames)

    def discard(self) -> None:
        self._take().discard()

    def _take(self) -> EpisodeWriter:
        if self._writer is None:
            raise RuntimeError("not recording")
        writer, self._writer, self._start_world = self._writer, None, None
        return writer
