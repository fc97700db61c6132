"""Goal image evaluation (the paper's Table II): generated goals against the true frame N ahead.

Samples are frames of held-out episodes (the id-hash split the trainer held out), spread evenly over
the set so the score is the same on every run; each is generated from the current static frame,
the instruction and the true progress (the middle of its bin, which floors back to the bin), and
compared with the real frame ``N`` steps later, ``N`` the low end of the model's goal offset.

The same frames are also scored for the trivial generator that returns the current frame unchanged:
N steps ahead most pixels have not moved, so copying sets the bar a generator has to clear on the
full frame, and fails exactly on the changed region, where a goal image says something.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grmg.datasets import WITH_TEXT, GoalGenDataConfig, GoalGenDataset, Selection, select_episodes
from grmg.evaluation.goal_metrics import RegionScores, score
from grmg.goalgen.generator import GoalGenerator


@dataclass(frozen=True)
class GoalEvalSettings:
    samples: int = 200
    split: str = "heldout"  # "heldout", "train" or "all"
    holdout: float = 0.1
    batch_size: int = 16
    seed: int = 0
    variants: tuple[str, ...] | None = None


@dataclass(frozen=True)
class GoalEvalReport:
    generated: RegionScores
    copy_current_frame: RegionScores

    def to_json(self) -> dict:
        return {"generated": self.generated.to_json(), "copy_current_frame": self.copy_current_frame.to_json()}


def _empty_split_error(data: str | Path, selection: Selection) -> ValueError:
    """Names the split, and says whether another split has episodes (a small folder's handful of
    episodes can all hash to one side)."""
    with_text = replace(selection, split="all", annotations=WITH_TEXT)
    n = len(select_episodes(data, with_text).episodes)
    if selection.split != "all" and n:
        return ValueError(
            f"{data}: none of its {n} episodes with text is on the {selection.split!r} side of the split "
            f"(holdout {selection.holdout}); use --split all (or the other side) for a folder this small"
        )
    return ValueError(f"{data}: no episodes with text to evaluate goal images on (split {selection.split!r})")


def evaluate_goal_images(
    generator: GoalGenerator,
    data: str | Path,
    settings: GoalEvalSettings = GoalEvalSettings(),
    progress: bool = True,
) -> GoalEvalReport:
    cfg = generator.config
    offset = cfg.goal_offset[0]
    selection = Selection(split=settings.split, holdout=settings.holdout, variants=settings.variants)
    data_config = GoalGenDataConfig(cfg.image_size, (offset, offset), past_offset=cfg.past_offset)
    dataset = GoalGenDataset.from_folder(data, selection, data_config)
    if len(dataset) == 0:
        raise _empty_split_error(data, selection)
    picks = np.linspace(0, len(dataset) - 1, min(settings.samples, len(dataset))).round().astype(int)
    generated, truth, current = [], [], []
    batches = range(0, len(picks), settings.batch_size)
    for k, start in enumerate(tqdm(batches, desc="goal images", unit="batch", disable=not progress)):
        samples = [dataset[int(i)] for i in picks[start : start + settings.batch_size]]
        now, goals, true = generator.generate_for_samples(samples, seed=settings.seed + k)
        generated.append(goals)
        truth.append(true)
        current.append(now)
    truth_all, current_all = np.concatenate(truth), np.concatenate(current)
    return GoalEvalReport(
        generated=score(np.concatenate(generated), truth_all, current_all),
        copy_current_frame=score(current_all, truth_all, current_all),
    )
