"""Which episodes of a recordings folder a dataset uses.

Selection happens on metadata only (``read_meta`` reads the summary, not the frames), so choosing
the first 10% of a thousand episodes costs milliseconds. Files that cannot be read are returned as
``skipped`` with their reason instead of raising, so one corrupt file never stops a training run,
and never silently joins it either: callers report them.
"""

from __future__ import annotations

import hashlib
import math
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path

from grmg.episodes import EpisodeError, EpisodeMeta, read_meta
from grmg.episodes.schema import ANNOTATIONS

WITH_TEXT = ("full", "no_action")  # what the goal generator trains on
WITH_ACTIONS = ("full", "no_text")  # what the policy trains on


@dataclass(frozen=True)
class Selection:
    """Filters applied in this order: annotation, variant, task, split, then ``fraction``.

    ``fraction`` keeps the first ``ceil(fraction * n)`` *fully-annotated* episodes of each task, in id
    order (ids start with their UTC creation time, so "first" means "recorded first"); episodes of
    other annotations are not thinned. That is the paper's data-scarcity setting: 10% of the labelled
    demonstrations, all of the partially-annotated data.
    """

    annotations: tuple[str, ...] = ANNOTATIONS
    variants: tuple[str, ...] | None = None  # None: every variant
    tasks: tuple[str, ...] | None = None  # None: every task (and episodes without a task)
    fraction: float = 1.0
    split: str = "all"  # "all", or "train" / "heldout": the two sides of the ``is_held_out`` split
    holdout: float = 0.1  # fraction of episodes (by id hash) on the held-out side

    def __post_init__(self) -> None:
        if self.split not in ("all", "train", "heldout"):
            raise ValueError(f"selection split must be 'all', 'train' or 'heldout'; got {self.split!r}")
        bad = [a for a in self.annotations if a not in ANNOTATIONS]
        if bad or not self.annotations:
            raise ValueError(f"selection annotations must be a non-empty subset of {list(ANNOTATIONS)}; got {bad}")
        if not (0.0 < self.fraction <= 1.0):
            raise ValueError(f"selection fraction must be in (0, 1]; got {self.fraction!r}")

    def keeps(self, meta: EpisodeMeta) -> bool:
        """Every filter but ``fraction``, which needs the whole folder."""
        if meta.annotation not in self.annotations:
            return False
        if self.variants is not None and meta.variant not in self.variants:
            return False
        if self.tasks is not None and meta.task not in self.tasks:
            return False
        return self.split == "all" or is_held_out(meta.id, self.holdout) == (self.split == "heldout")


@dataclass(frozen=True)
class SelectedEpisodes:
    episodes: list[tuple[Path, EpisodeMeta]]  # sorted by id
    skipped: list[tuple[Path, str]]  # unreadable files and why

    def __len__(self) -> int:
        return len(self.episodes)


def select_episodes(folder: str | Path, selection: Selection = Selection()) -> SelectedEpisodes:
    """Episodes of ``folder`` (top level only: ``quarantine/`` and ``trash/`` are never read)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"recordings folder {folder} does not exist")
    kept: list[tuple[Path, EpisodeMeta]] = []
    skipped: list[tuple[Path, str]] = []
    for path in sorted(folder.glob("*.mcap")):
        try:
            meta = read_meta(path)
        except EpisodeError as e:
            skipped.append((path, e.reason))
            continue
        if selection.keeps(meta):
            kept.append((path, meta))
    kept.sort(key=lambda pm: pm[1].id)
    if selection.fraction < 1.0:
        kept = _first_fraction(kept, selection.fraction)
    return SelectedEpisodes(kept, skipped)


def _first_fraction(episodes: list[tuple[Path, EpisodeMeta]], fraction: float) -> list[tuple[Path, EpisodeMeta]]:
    by_task: dict[str, list[str]] = defaultdict(list)
    for _, meta in episodes:
        if meta.annotation == "full":
            by_task[meta.task].append(meta.id)
    keep_ids = {i for ids in by_task.values() for i in ids[: math.ceil(fraction * len(ids))]}
    return [(p, m) for p, m in episodes if m.annotation != "full" or m.id in keep_ids]


def is_held_out(episode_id: str, fraction: float) -> bool:
    """A stable train/held-out split by hashing the id: an episode keeps its side as the folder grows."""
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"held-out fraction must be in [0, 1); got {fraction!r}")
    return int(hashlib.sha1(episode_id.encode()).hexdigest()[:8], 16) / 0x1_0000_0000 < fraction


def restrict(selection: Selection, allowed: tuple[str, ...]) -> Selection:
    """The selection narrowed to the annotations a dataset can use (e.g. WITH_TEXT for goal generation)."""
    kept = tuple(a for a in selection.annotations if a in allowed)
    if not kept:
        raise ValueError(f"selection annotations {list(selection.annotations)} include none of {list(allowed)}")
    return replace(selection, annotations=kept)
