"""Episode contents for the data loaders: states and actions in memory, camera frames from a store.

Two frame stores answer the same question ("frames i, j, k of camera c at size S"):

- ``JpegFrames`` keeps the JPEG payloads and decodes (and resizes) on every request: no setup cost,
  but a policy window of 10 steps needs ~40 JPEG decodes per sample.
- ``CachedFrames`` reads a decoded ``uint8`` array, memory-mapped from a ``.npy`` file written once
  per episode, camera and size by ``FrameCache``: a request is a slice copy. This is what training
  uses, so the GPU never waits on JPEG decoding; the benchmark ``benchmarks/speed/dataset_speed.py``
  measures both.

The cache key is the episode id, its creation time, its length and the image size: relabelling
(which rewrites the file but keeps every frame) does not invalidate it, a different recording with
a recycled id does. Cache files are written to a temporary name and renamed, so DataLoader workers
racing to fill the same entry, or a killed process, never leave a torn array behind.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from tqdm import tqdm

from grmg.datasets.selection import Selection, restrict, select_episodes
from grmg.episodes import EpisodeMeta, read_episode
from grmg.episodes.codec import decode_jpeg
from grmg.images import resize_square


class FrameStore(Protocol):
    def get(self, camera: str, indices: np.ndarray) -> np.ndarray:
        """(len(indices), S, S, 3) uint8 frames of ``camera``."""
        ...


@dataclass
class JpegFrames:
    jpegs: dict[str, list[bytes]]
    size: int

    def get(self, camera: str, indices: np.ndarray) -> np.ndarray:
        frames = self.jpegs[camera]
        return np.stack([resize_square(decode_jpeg(frames[i]), self.size) for i in indices])


@dataclass
class CachedFrames:
    arrays: dict[str, np.ndarray]  # camera -> (N, S, S, 3) uint8, usually a read-only memmap

    def get(self, camera: str, indices: np.ndarray) -> np.ndarray:
        return np.asarray(self.arrays[camera][indices])


@dataclass
class EpisodeData:
    """What a dataset needs from one episode; arrays are float32 (the models' precision)."""

    path: Path
    meta: EpisodeMeta
    length: int
    states: np.ndarray | None  # (N, 15) or None for video episodes
    actions: np.ndarray | None  # (N, 7) or None for no_action episodes
    frames: FrameStore


def default_cache_dir(recordings: str | Path) -> Path:
    """Where training commands keep a folder's frame cache unless told otherwise: beside the episodes,
    so every run on that folder (goal generator, policy pretrain and finetune) decodes each frame once.
    The folder is a hidden subfolder, which episode listings never read."""
    return Path(recordings) / ".cache" / "frames"


def cache_key(meta: EpisodeMeta, length: int, size: int) -> str:
    digest = hashlib.sha1(f"{meta.id}|{meta.created}|{length}".encode()).hexdigest()[:12]
    return f"{meta.id}-{digest}-{size}px"


class FrameCache:
    """Decoded, resized frames on disk, one ``.npy`` per (episode, camera, size), memory-mapped."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)

    def paths(self, meta: EpisodeMeta, length: int, size: int, cameras: tuple[str, ...]) -> dict[str, Path]:
        key = cache_key(meta, length, size)
        return {cam: self.folder / f"{key}.{cam}.npy" for cam in cameras}

    def load(self, meta: EpisodeMeta, size: int, jpegs: dict[str, list[bytes]]) -> CachedFrames:
        """Memory-map the entry, decoding ``jpegs`` (camera -> payloads) first for any missing camera."""
        length = len(next(iter(jpegs.values())))
        paths = self.paths(meta, length, size, tuple(jpegs))
        for cam, target in paths.items():
            if target.exists():
                continue
            self.folder.mkdir(parents=True, exist_ok=True)
            frames = JpegFrames(jpegs, size).get(cam, np.arange(length))
            tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
            with open(tmp, "wb") as fh:
                np.save(fh, frames)
            os.replace(tmp, target)
        return CachedFrames({cam: np.load(p, mmap_mode="r") for cam, p in paths.items()})


def load_episodes(
    episodes: list[tuple[Path, EpisodeMeta]],
    size: int,
    cameras: tuple[str, ...],
    cache: FrameCache | None,
    progress: bool = False,
) -> list[EpisodeData]:
    """Read every selected episode once: states and actions into memory, frames into a store."""
    out = []
    for path, _ in tqdm(episodes, desc="loading episodes", unit="ep", disable=not progress):
        episode = read_episode(path, decode_images=False)
        n = len(episode)
        jpegs = {cam: episode.jpegs[cam] for cam in cameras}
        frames: FrameStore = JpegFrames(jpegs, size) if cache is None else cache.load(episode.meta, size, jpegs)
        states = None if episode.states is None else episode.states.astype(np.float32)
        actions = None if episode.actions is None else episode.actions.astype(np.float32)
        out.append(EpisodeData(path, episode.meta, n, states, actions, frames))
    return out


def load_folder(
    folder: str | Path,
    selection: Selection,
    allowed: tuple[str, ...],
    size: int,
    cameras: tuple[str, ...],
    cache_dir: str | Path | None,
    progress: bool,
) -> tuple[list[EpisodeData], list[tuple[Path, str]]]:
    """Select (narrowed to the ``allowed`` annotations) and load; also the unreadable files, for reporting."""
    chosen = select_episodes(folder, restrict(selection, allowed))
    cache = FrameCache(cache_dir) if cache_dir is not None else None
    return load_episodes(chosen.episodes, size, cameras, cache, progress), chosen.skipped
