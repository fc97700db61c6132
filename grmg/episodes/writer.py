"""Recording one episode to ``<folder>/<id>.mcap.partial`` and publishing it as ``<id>.mcap`` on save.

Crash safety is the point of this module (docs/architecture.md, "Episode files"): the metadata
record goes first, chunks are small and are flushed *and fsynced* at least every ``flush_every_s``
of wall time or ``flush_every_frames`` frames, so a process killed mid-episode loses at most the
last chunk. The finished file only appears under its final name through an atomic rename after a
final fsync, so a ``*.mcap`` file is always complete; anything still named ``*.mcap.partial`` is
left for ``recovery.recover_partial``. From the instant the partial appears until it is renamed into
place or unlinked, the writer holds its exclusive ``flock`` (``locks.create_locked``), so a listing
or a recovery pass never touches a live file.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np

from grmg.episodes.codec import ObservationLike, encode_step
from grmg.episodes.locks import create_locked
from grmg.episodes.mcapio import EpisodeMcap, fsync_dir, publish
from grmg.episodes.schema import EpisodeMeta

EPISODE_SUFFIX = ".mcap"
PARTIAL_SUFFIX = ".mcap.partial"


@dataclass(frozen=True)
class WriterConfig:
    jpeg_quality: int = 90
    chunk_size: int = 256 * 1024  # bytes; a chunk is closed when it grows past this
    flush_every_s: float = 0.5  # wall time between durable flushes: a crash loses at most this much
    flush_every_frames: int = 10  # ... or after this many frames, whichever comes first


class EpisodeWriter:
    """Write frames of one episode; call ``save`` or ``discard`` exactly once (or use ``with``).

    Leaving a ``with`` block without either (an exception, or a forgotten save) closes the file and
    keeps the partial for recovery: recorded data is never thrown away implicitly.
    """

    def __init__(self, folder: str | Path, meta: EpisodeMeta, config: WriterConfig = WriterConfig()) -> None:
        meta.validate()
        self.meta = meta
        self.config = config
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise NotADirectoryError(f"{self.folder}: is a file, not a folder; episodes are written into a folder")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / f"{meta.id}{EPISODE_SUFFIX}"
        self.partial_path = self.folder / f"{meta.id}{PARTIAL_SUFFIX}"
        if self.path.exists():
            raise FileExistsError(f"{self.path} already exists; episode ids must be unique")
        self._fh = create_locked(self.partial_path)  # held as long as the writer lives
        fsync_dir(self.folder)
        self._start_ns = time.time_ns()
        self._mcap = EpisodeMcap(self._fh, meta, config.chunk_size)
        self._frames = 0
        self._durable = 0
        self._last_sync = time.monotonic()
        self._closed = False

    @property
    def frames(self) -> int:
        return self._frames

    @property
    def durable_frames(self) -> int:
        """Frames that are fsynced to disk and would survive a crash right now."""
        return self._durable

    def add_frame(self, obs: ObservationLike, action: np.ndarray | list[float] | None = None) -> None:
        """Append one control step: the observation and the action taken from it (None iff no_action)."""
        self._check_open()
        step = self._frames
        log_time = self._start_ns + round(step * 1e9 / self.meta.control_hz)
        messages = encode_step(obs, action, self._mcap.topics, log_time, self.config.jpeg_quality)
        for topic, data in messages:
            self._mcap.add(topic, step, log_time, data)
        self._frames += 1
        pending = self._frames - self._durable
        if pending >= self.config.flush_every_frames or time.monotonic() - self._last_sync >= self.config.flush_every_s:
            self.flush()

    def flush(self) -> None:
        """Make every frame added so far durable (chunk closed, written, fsynced)."""
        self._check_open()
        self._mcap.sync()
        self._durable = self._frames
        self._last_sync = time.monotonic()

    def save(self, success: bool | None = None, interrupted: bool = False) -> Path:
        """Finalise and atomically publish ``<id>.mcap``; returns its path. The lock is released only
        after the rename, so nobody sees the finished partial as an abandoned one."""
        self._check_open()
        if self._frames == 0:
            raise ValueError(f"{self.partial_path}: cannot save an episode with no frames; discard() it")
        self.meta = self.meta.with_(success=success, interrupted=interrupted)
        self._mcap.finish(self.meta)
        try:
            publish(self.partial_path, self.path)
        finally:
            self._close()
        return self.path

    def discard(self) -> None:
        """Throw the recording away on purpose (e.g. the operator pressed "discard"); the file is
        unlinked before the lock is released."""
        self._check_open()
        try:
            self.partial_path.unlink()
            fsync_dir(self.folder)
        finally:
            self._close()

    def _close(self) -> None:
        self._closed = True
        self._fh.close()  # also releases the flock

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"{self.partial_path}: writer already saved, discarded or closed")

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if not self._closed:
            try:
                self.flush()
            finally:
                self._close()
