"""Goal-generation samples (docs/architecture.md, "Goal generator"): every frame of every episode with text.

A sample is the current static frame, the static frame ``N`` steps ahead (clamped to the last frame),
the instruction and the progress bin of the current frame; with ``past_offset`` P also the frame P
steps before it (clamped to the first frame), which shows the model how the scene is moving.
GR-MG's code draws N uniformly from 20-22 at 30 Hz, about 0.7 s; at our 10 Hz that is 7 steps, the
default. The draw is a pure function of (seed, sample index), so a resumed run sees exactly the
samples the interrupted one would have.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from torch.utils.data import Dataset

from grmg.datasets.frames import EpisodeData, load_folder
from grmg.datasets.selection import WITH_TEXT, Selection
from grmg.progress import progress_bin


@dataclass(frozen=True)
class GoalGenDataConfig:
    image_size: int = 64
    goal_offset: tuple[int, int] = (7, 7)  # inclusive range of N, in control steps
    seed: int = 0
    past_offset: int = 0  # P > 0: samples also carry "past", the frame P steps before the current one

    def __post_init__(self) -> None:
        lo, hi = self.goal_offset
        if not 1 <= lo <= hi:
            raise ValueError(f"goal_offset must satisfy 1 <= lo <= hi; got {self.goal_offset}")
        if self.past_offset < 0:
            raise ValueError(f"past_offset must be at least 0; got {self.past_offset}")


def chw(frames: np.ndarray) -> np.ndarray:
    """(..., H, W, 3) -> (..., 3, H, W), contiguous: the layout torch convolutions take."""
    return np.ascontiguousarray(np.moveaxis(frames, -1, -3))


class GoalGenDataset(Dataset):
    def __init__(
        self,
        episodes: list[EpisodeData],
        config: GoalGenDataConfig = GoalGenDataConfig(),
        skipped: list[tuple[Path, str]] | None = None,
    ) -> None:
        no_text = [e.meta.id for e in episodes if not e.meta.instruction]
        if no_text:
            raise ValueError(f"goal generation needs an instruction; episodes without one: {no_text[:5]}")
        self.episodes = episodes
        self.config = config
        self.skipped = skipped or []  # unreadable files of the folder, for the caller to report
        self.index = np.array([(e, t) for e, ep in enumerate(episodes) for t in range(ep.length)], dtype=np.int64)

    @classmethod
    def from_folder(
        cls,
        folder: str | Path,
        selection: Selection | None = None,
        config: GoalGenDataConfig = GoalGenDataConfig(),
        cache_dir: str | Path | None = None,
        progress: bool = False,
    ) -> GoalGenDataset:
        """Every selected episode with text; ``cache_dir`` None decodes JPEGs on every access."""
        selection = selection or Selection()
        size = config.image_size
        episodes, skipped = load_folder(folder, selection, WITH_TEXT, size, ("static",), cache_dir, progress)
        return cls(episodes, config, skipped)

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict:
        e, t = (int(x) for x in self.index[i])
        ep = self.episodes[e]
        lo, hi = self.config.goal_offset
        offset = int(np.random.default_rng([self.config.seed, i]).integers(lo, hi + 1))
        goal = min(t + offset, ep.length - 1)
        past = max(t - self.config.past_offset, 0)
        wanted = [t, goal, past] if self.config.past_offset else [t, goal]  # no frame read that goes unused
        frames = ep.frames.get("static", np.array(wanted))
        extra = {"past": chw(frames[2]), "past_frame": past} if self.config.past_offset else {}
        return {
            "image": chw(frames[0]),
            "goal": chw(frames[1]),
            "instruction": ep.meta.instruction,
            "progress_bin": progress_bin(t, ep.length),
            "episode": ep.meta.id,
            "frame": t,
            "goal_frame": goal,
            **extra,
        }
