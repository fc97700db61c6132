"""Torch datasets over a recordings folder, and the decoded-frame cache that feeds them.

``GoalGenDataset`` serves the goal generator (every episode with text), ``PolicyDataset`` the policy
(every episode with actions). Both take a ``Selection`` (annotation, variant, task, fraction).
"""

from grmg.datasets.frames import EpisodeData, FrameCache, default_cache_dir, load_episodes
from grmg.datasets.goalgen_dataset import GoalGenDataConfig, GoalGenDataset
from grmg.datasets.policy_dataset import PolicyDataConfig, PolicyDataset
from grmg.datasets.selection import WITH_ACTIONS, WITH_TEXT, Selection, is_held_out, select_episodes

__all__ = [
    "WITH_ACTIONS",
    "WITH_TEXT",
    "EpisodeData",
    "FrameCache",
    "GoalGenDataConfig",
    "GoalGenDataset",
    "PolicyDataConfig",
    "PolicyDataset",
    "Selection",
    "default_cache_dir",
    "is_held_out",
    "load_episodes",
    "select_episodes",
]
