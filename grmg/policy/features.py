"""The frozen backbone's features, computed once per frame: cached on disk for training, memoised
in the agent.

Training. A window of h steps needs 2h camera images and a goal; running EfficientNet on all of them
for every sample would cost ~100x the trainable part. The backbone is frozen, so each frame's
features never change: ``FeatureCache`` computes them once per (episode, role, size, copy) and
memory-maps them as float16 ``.npy`` files, and ``FeatureWindows`` swaps a window's pixels for
them. Augmentation has to happen before the backbone, so the cache holds ``copies`` versions of
every episode: copy 0 is the frames as recorded, each further copy the whole episode under one
random ``Jitter`` (a shift of a few pixels and a brightness / contrast / saturation / hue change),
the same for every frame, camera and goal of that copy, so a window and its goal stay consistent.
Each sample picks its copy at random; the frames a policy will meet on an unseen scene variant's
lighting and colours are then not the first colour shift it has seen.

Inference. ``FrameFeatures`` runs the backbone on the agent's frames and remembers the last few
by their bytes, so a closed-loop step encodes only its new frame, not the whole history again.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset
from tqdm import tqdm

from grmg.datasets.frames import cache_key
from grmg.datasets.policy_dataset import PolicyDataset
from grmg.episodes import EpisodeMeta, read_episode
from grmg.episodes.folder import list_episodes
from grmg.images import resize_square
from grmg.policy.backbone import load_backbone
from grmg.policy.config import PolicyConfig
from grmg.policy.feature_encoder import feature_roles

CACHE_VERSION = 1  # bump when the backbone, the jitter or the file layout changes
ROLE_CAMERA = {"static": "static", "wrist": "wrist", "goal": "static", "locate": "static"}  # goal, locate: static
ENCODE_BATCH = 64


@dataclass(frozen=True)
class Jitter:
    """One cached copy's augmentation. Shifts are in pixels of a 128 px image (scaled per size)."""

    dy: int = 0
    dx: int = 0
    brightness: float = 0.0  # added, as a fraction of full scale
    contrast: float = 1.0
    saturation: float = 1.0
    hue: float = 0.0  # fraction of the colour circle

    @classmethod
    def draw(cls, rng: np.random.Generator, shift: int = 6) -> Jitter:
        dy, dx = (int(v) for v in rng.integers(-shift, shift + 1, 2))
        return cls(
            dy,
            dx,
            float(rng.uniform(-0.12, 0.12)),
            float(rng.uniform(0.75, 1.25)),
            float(rng.uniform(0.7, 1.3)),
            float(rng.uniform(-0.04, 0.04)),
        )

    def pixels(self, size: int) -> tuple[int, int]:
        """(dy, dx): the shift in pixels at ``size`` (the draw's are at 128 px)."""
        return round(self.dy * size / 128), round(self.dx * size / 128)

    def shift(self, size: int) -> np.ndarray:
        """(2,) float32: where a frame of ``size`` px shifted by this jitter looks, as (x, y) in
        ``cell_grid`` units: the shifted frame's point p shows the original's p + shift."""
        dy, dx = self.pixels(size)
        return np.array([2 * dx / size, 2 * dy / size], np.float32)

    def apply(self, frames: np.ndarray) -> np.ndarray:
        """(N, S, S, 3) uint8 -> the same frames shifted (edges replicated) and recoloured."""
        s = frames.shape[1]
        dy, dx = self.pixels(s)
        pad = max(abs(dy), abs(dx))
        if pad:
            padded = np.pad(frames, ((0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
            frames = padded[:, pad + dy : pad + dy + s, pad + dx : pad + dx + s]
        x = frames.astype(np.float32) / 255.0
        if self.hue:
            hsv = np.stack([cv2.cvtColor(f, cv2.COLOR_RGB2HSV) for f in x])  # float: H in degrees
            hsv[..., 0] = (hsv[..., 0] + 360.0 * self.hue) % 360.0
            x = np.stack([cv2.cvtColor(f, cv2.COLOR_HSV2RGB) for f in hsv])
        grey = x.mean(-1, keepdims=True)
        x = grey + (x - grey) * self.saturation
        x = (x - x.mean((1, 2, 3), keepdims=True)) * self.contrast + x.mean((1, 2, 3), keepdims=True)
        x = x + self.brightness
        return (np.clip(x, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def episode_seed(meta: EpisodeMeta) -> int:
    """A seed from the episode id alone, so whatever is cached for an episode is reproducible."""
    return int.from_bytes(hashlib.sha1(meta.id.encode()).digest()[:4], "little")


def copy_jitters(meta: EpisodeMeta, copies: int) -> list[Jitter]:
    """Copy 0 is untouched; the others derive from the episode id alone."""
    rng = np.random.default_rng([CACHE_VERSION, episode_seed(meta)])
    return [Jitter()] + [Jitter.draw(rng) for _ in range(copies - 1)]


@torch.inference_mode()
def encode(backbone: torch.nn.Module, frames: np.ndarray) -> np.ndarray:
    """(N, S, S, 3) uint8 -> (N, C, m, m) float16 features, in batches."""
    out = []
    for i in range(0, len(frames), ENCODE_BATCH):
        x = torch.from_numpy(np.ascontiguousarray(frames[i : i + ENCODE_BATCH])).permute(0, 3, 1, 2)
        out.append(backbone(x.contiguous(memory_format=torch.channels_last)).to(torch.float16).numpy())
    return np.concatenate(out)


class FeatureCache:
    """``<folder>/<cut>-v<version>/<episode key>.<camera>.<copies>x.npy``: (copies, N, C, m, m) float16,
    memory-mapped, one file per camera, size and backbone cut (roles that share all three share it)."""

    def __init__(self, folder: str | Path, config: PolicyConfig) -> None:
        self.folder = Path(folder)
        self.roles = feature_roles(config)
        self.sizes = {role: size for role, (_, size) in self.roles.items()}
        self.copies = config.feature_copies
        self.name = self._folder_name(config.backbone)  # the encoder's backbone: the generated goals' folder
        self._backbones: dict[str, torch.nn.Module] = {}

    @staticmethod
    def _folder_name(cut: str) -> str:
        return f"{cut}-v{CACHE_VERSION}"

    def _path(self, meta: EpisodeMeta, length: int, role: str) -> Path:
        """The goal is a static frame: at the static camera's size it shares the static file."""
        cut, size = self.roles[role]
        key = cache_key(meta, length, size)
        return self.folder / self._folder_name(cut) / f"{key}.{ROLE_CAMERA[role]}.{self.copies}x.npy"

    def missing(self, meta: EpisodeMeta, length: int) -> dict[Path, str]:
        """The feature files of an episode that are not on disk yet, each with the role it serves."""
        targets = {role: self._path(meta, length, role) for role in self.roles}
        return {target: role for role, target in targets.items() if not target.exists()}

    def load(self, path: Path, meta: EpisodeMeta, length: int) -> dict[str, np.ndarray]:
        """role -> features of the episode at ``path``, computing and writing any that are missing."""
        targets = {role: self._path(meta, length, role) for role in self.roles}
        missing = self.missing(meta, length)
        if missing:
            self._compute(path, meta, {role: target for target, role in missing.items()})
        arrays = {target: np.load(target, mmap_mode="r") for target in set(targets.values())}
        return {role: arrays[target] for role, target in targets.items()}

    def _compute(self, path: Path, meta: EpisodeMeta, targets: dict[str, Path]) -> None:
        images = read_episode(path).images
        for role, target in targets.items():
            frames = np.stack([resize_square(f, self.sizes[role]) for f in images[ROLE_CAMERA[role]]])
            self.store(target, meta, frames, role)

    def store(self, target: Path, meta: EpisodeMeta, frames: np.ndarray, role: str = "goal") -> None:
        """Encode every cached copy of an episode's ``frames`` (each under its copy's jitter) through
        ``role``'s backbone cut and write them to ``target``; each cut is loaded on first use, so a full
        cache never loads one."""
        cut = self.roles[role][0]
        if cut not in self._backbones:
            self._backbones[cut] = load_backbone(cut).to(memory_format=torch.channels_last)
        backbone = self._backbones[cut]
        feats = np.stack([encode(backbone, jitter.apply(frames)) for jitter in copy_jitters(meta, self.copies)])
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as fh:
            np.save(fh, feats)
        os.replace(tmp, target)  # a killed run or a racing worker never leaves a torn file


def fill_cache(folder: str | Path, cache: FeatureCache, shard: int = 0, shards: int = 1, progress: bool = True) -> int:
    """Compute the features of every ``shard``-th finished episode of a recordings folder (with
    ``shards`` processes the cache fills in parallel before a training run). Returns the count."""
    entries = [e for e in list_episodes(folder, recover=False) if e.meta is not None and e.frames][shard::shards]
    for entry in tqdm(entries, desc=f"backbone features {shard + 1}/{shards}", unit="ep", disable=not progress):
        cache.load(entry.path, entry.meta, entry.frames)
    return len(entries)


def _fill_shard(folder: str, features: str, config: PolicyConfig, shard: int, shards: int) -> int:
    torch.set_num_threads(1)  # one core per process: the processes are the parallelism
    return fill_cache(folder, FeatureCache(features, config), shard, shards, progress=False)


def fill_cache_parallel(folder: str | Path, features: str | Path, config: PolicyConfig, jobs: int) -> int:
    """``fill_cache`` split over ``jobs`` fresh processes (spawned, so no torch thread pool of this
    one is inherited mid-use); the training loop then finds every file. Returns the episode count."""
    if jobs < 1:
        raise ValueError(f"feature jobs must be at least 1, got {jobs}")
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=context) as pool:
        shards = [pool.submit(_fill_shard, str(folder), str(features), config, j, jobs) for j in range(jobs)]
        return sum(shard.result() for shard in shards)


class FeatureWindows(Dataset):
    """``PolicyDataset`` windows with the cameras and the goal as cached backbone features: the
    same steps, goal frame, masks and targets; only ``static``, ``wrist`` and ``goal`` change, and
    ``copy`` says which cached copy they come from."""

    def __init__(self, windows: PolicyDataset, cache: FeatureCache, progress: bool = False) -> None:
        self.windows = windows
        self.copies = cache.copies
        episodes = tqdm(windows.episodes, desc="backbone features", unit="ep", disable=not progress)
        self.features = [cache.load(ep.path, ep.meta, ep.length) for ep in episodes]
        size = cache.sizes.get("locate")  # a locator's rays follow each copy's shift
        shifts = lambda meta: np.stack([j.shift(size) for j in copy_jitters(meta, self.copies)])  # noqa: E731
        self.shifts = [shifts(ep.meta) for ep in windows.episodes] if size else []

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, i: int) -> dict:
        sample = self.windows[i]
        e, s = (int(x) for x in self.windows.index[i])
        n, h = self.windows.episodes[e].length, self.windows.config.history
        steps = np.minimum(s + np.arange(h), n - 1)
        copy = int(np.random.randint(self.copies))  # seeded per stream position by the trainer
        feats = self.features[e]
        sample["static"] = np.array(feats["static"][copy, steps])
        sample["wrist"] = np.array(feats["wrist"][copy, steps])
        sample["goal"] = np.array(feats["goal"][copy, sample["goal_frame"]])
        if "locate" in feats:
            sample["locate"] = np.array(feats["locate"][copy, steps])
            sample["locate_shift"] = self.shifts[e][copy]
        sample["copy"] = copy
        return sample


class FrameFeatures:
    """The backbone on the agent's frames, each distinct frame encoded once per role."""

    def __init__(self, config: PolicyConfig, device: torch.device, capacity: int = 64) -> None:
        self.roles = feature_roles(config)
        self.device = device
        self.capacity = capacity
        cuts = {cut for cut, _ in self.roles.values()}
        self.backbones = {cut: load_backbone(cut).to(device, memory_format=torch.channels_last) for cut in cuts}
        self._memo: OrderedDict[tuple[str, bytes], torch.Tensor] = OrderedDict()

    def __call__(self, role: str, frames: np.ndarray) -> torch.Tensor:
        """(T, H, W, 3) uint8 -> (T, C, m, m) float features on the device."""
        cut, size = self.roles[role]
        resized = [resize_square(f, size) for f in frames]
        keys = [(role, hashlib.blake2b(f.tobytes(), digest_size=16).digest()) for f in resized]
        new = [i for i, k in enumerate(keys) if k not in self._memo]
        if new:
            x = torch.from_numpy(np.stack([resized[i] for i in new])).permute(0, 3, 1, 2).to(self.device)
            with torch.inference_mode():
                feats = self.backbones[cut](x.contiguous(memory_format=torch.channels_last)).to(torch.float16)
            for i, f in zip(new, feats, strict=True):
                self._memo[keys[i]] = f.clone()
        for k in keys:
            self._memo.move_to_end(k)
        while len(self._memo) > self.capacity:
            self._memo.popitem(last=False)
        return torch.stack([self._memo[k] for k in keys]).float()
