"""The goal generator's own goals as training goals for a share of the policy's windows.

Why. In closed loop the policy reads goals the generator made from the current frame: one-step
samples that blend the current frame with a blurry guess of the next few steps. Trained only on real
future frames, a policy learns to read where the gripper goes off a sharp goal and is misled by a
blurry one; measured on the weakest tasks, the keypose-input policy solved 56% with true future
frames as goals and 20% with generated ones (benchmarks/results/goalgen_closed_loop.md). With
``PolicyConfig.generated_goals`` p, a share p of the training windows gets instead the goal that the
generator makes from a frame just before the window's anchor, as the agent would have made it, so the
policy learns how far a generated goal can be trusted.

The generator is run once per episode, not per sample: ``GeneratedGoalCache`` generates a goal from
every ``STRIDE``-th static frame (the episode's instruction, the true progress of that frame, a seed
from the episode id), applies each cached copy's jitter to it and encodes it with the frozen
backbone, and stores ``(copies, ceil(N / STRIDE), C, m, m)`` float16 beside the camera features,
keyed by the generator's fingerprint (weights and sampling settings), so another generator never
reads these goals. ``goal_index`` picks, for a window anchored at frame ``a``, one of the generated
frames ``g <= a`` with ``a - g < LAG``: the agent regenerates every N - 1 = 6 steps (the shipped
generator's N is 7), so its goal is 0-5 steps old.

The policy package does not import the goal generator: anything with ``fingerprint`` and the
``generate`` call of ``grmg.goalgen.GoalGenerator`` serves (the training command passes one).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from torch.utils.data import Dataset
from tqdm import tqdm

from grmg.datasets.frames import cache_key
from grmg.episodes import EpisodeMeta, read_episode
from grmg.images import resize_square
from grmg.policy.features import FeatureCache, FeatureWindows, episode_seed

STRIDE = 3  # a goal generated from every third frame
LAG = 6  # a window's goal was generated 0..LAG-1 steps before its anchor


class GoalMaker(Protocol):
    """What the cache needs of a goal generator (``grmg.goalgen.GoalGenerator`` is one)."""

    @property
    def fingerprint(self) -> str: ...

    def generate(
        self, image: np.ndarray, instruction: str | Sequence[str], progress: float | Sequence[float] = 0.0,
        seed: int | None = None,
    ) -> np.ndarray: ...  # fmt: skip


def generation_frames(length: int) -> np.ndarray:
    """The frames of an episode of ``length`` steps that goals are generated from."""
    return np.arange(0, length, STRIDE)


def goal_index(anchor: int, rng: np.random.RandomState | None = None) -> int:
    """A random row of the cached goals for a window anchored at ``anchor``: generated from a frame
    0..LAG-1 steps before it (or the first frame, for an anchor that close to the start)."""
    lo = -(-max(0, anchor - LAG + 1) // STRIDE)  # the first generation frame within LAG of the anchor
    hi = anchor // STRIDE
    return int((rng or np.random).randint(lo, hi + 1))


class GeneratedGoalCache:
    """``<features>/<backbone>-v<N>/<episode key>.generated-<fingerprint>.<copies>x.npy``, memory-mapped."""

    def __init__(self, features: FeatureCache, generator: GoalMaker) -> None:
        self.features = features
        self.size = features.sizes["goal"]
        self.generator = generator
        self.tag = f"generated-{generator.fingerprint}"

    def path(self, meta: EpisodeMeta, length: int) -> Path:
        key = cache_key(meta, length, self.size)
        return self.features.folder / self.features.name / f"{key}.{self.tag}.{self.features.copies}x.npy"

    def load(self, path: Path, meta: EpisodeMeta, length: int) -> np.ndarray:
        """The episode's encoded generated goals, generating and writing them first when missing."""
        target = self.path(meta, length)
        if not target.exists():
            self._compute(path, meta, length, target)
        return np.load(target, mmap_mode="r")

    def _compute(self, path: Path, meta: EpisodeMeta, length: int, target: Path) -> None:
        frames = generation_frames(length)
        images = read_episode(path).images["static"]
        offset = self.generator.config.past_offset
        past = images[np.maximum(frames - offset, 0)] if offset else None
        progress = [(int(f) + 1) / length for f in frames]
        goals = self.generator.generate(images[frames], meta.instruction, progress, seed=episode_seed(meta), past=past)
        self.features.store(target, meta, np.stack([resize_square(g, self.size) for g in goals]))


class GeneratedGoalWindows(Dataset):
    """``FeatureWindows`` whose goal is, with probability ``share``, the generator's goal from just
    before the window's anchor, in the same cached copy as the cameras (``goal_generated`` says
    which; the draw comes from NumPy's global generator, which the trainer seeds per sample)."""

    def __init__(
        self, windows: FeatureWindows, cache: GeneratedGoalCache, share: float, progress: bool = False
    ) -> None:
        if not 0 < share <= 1:
            raise ValueError(f"the share of generated goals must be in (0, 1], got {share}")
        self.windows, self.share = windows, share
        episodes = tqdm(windows.windows.episodes, desc="generated goals", unit="ep", disable=not progress)
        self.goals = [cache.load(ep.path, ep.meta, ep.length) for ep in episodes]

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, i: int) -> dict:
        sample = self.windows[i]
        sample["goal_generated"] = bool(np.random.random() < self.share)
        if sample["goal_generated"]:
            e = int(self.windows.windows.index[i][0])
            sample["goal"] = np.array(self.goals[e][sample["copy"], goal_index(sample["anchor"])])
        return sample
