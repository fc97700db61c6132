"""Goal image evaluation (the paper's Table II): generated goals against the true frame N ahead.

Samples are frames of held-out episodes (the id-hash split the trainer held out), spread evenly over
the set so the score is the same on every run; each is generated from the current static frame,
the instruction and the true progress (the middle of its bin, which floors back to the bin), and
compared with the real frame ``N`` steps later, ``N`` the low end of the model's goal offset.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grmg.datasets import GoalGenDataConfig, GoalGenDataset, Selection
from grmg.evaluation.goal_metrics import GoalImageScores, score
from grmg.goalgen.config import GoalGenConfig
from grmg.goalgen.generator import GoalGenerator


class CopyCurrentFrame:
    """The trivial goal generator: the goal is the current frame, unchanged. N steps ahead most pixels
    have not moved, so this sets the bar a generator has to clear before its goals say anything (and
    mean PSNR flatters it: frames where the arm stood still score near-infinite dB)."""

    def __init__(self, config: GoalGenConfig) -> None:
        self.config = config  # the resolution and goal offset to evaluate at

    def generate(self, image: np.ndarray, instruction: object, progress: object, seed: int | None = None) -> np.ndarray:
        return image.copy()


@dataclass(frozen=True)
class GoalEvalSettings:
    samples: int = 200
    split: str = "heldout"  # "heldout", "train" or "all"
    holdout: float = 0.1
    batch_size: int = 16
    seed: int = 0
    variants: tuple[str, ...] | None = None


def evaluate_goal_images(
    generator: GoalGenerator | CopyCurrentFrame,
    data: str | Path,
    settings: GoalEvalSettings = GoalEvalSettings(),
    progress: bool = True,
) -> GoalImageScores:
    cfg = generator.config
    offset = cfg.goal_offset[0]
    selection = Selection(split=settings.split, holdout=settings.holdout, variants=settings.variants)
    dataset = GoalGenDataset.from_folder(data, selection, GoalGenDataConfig(cfg.image_size, (offset, offset)))
    if len(dataset) == 0:
        raise ValueError(f"{data}: no {settings.split} episodes with text to evaluate goal images on")
    picks = np.linspace(0, len(dataset) - 1, min(settings.samples, len(dataset))).round().astype(int)
    generated, truth = [], []
    batches = range(0, len(picks), settings.batch_size)
    for k, start in enumerate(tqdm(batches, desc="goal images", unit="batch", disable=not progress)):
        samples = [dataset[int(i)] for i in picks[start : start + settings.batch_size]]
        current = np.stack([s["image"].transpose(1, 2, 0) for s in samples])
        prog = [(s["progress_bin"] + 0.5) / 10 for s in samples]
        generated.append(generator.generate(current, [s["instruction"] for s in samples], prog, seed=settings.seed + k))
        truth.append(np.stack([s["goal"].transpose(1, 2, 0) for s in samples]))
    return score(np.concatenate(generated), np.concatenate(truth))
