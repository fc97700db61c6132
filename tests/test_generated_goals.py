"""Training the policy on the goal generator's own goals: which generated goal a window gets, the
cache of their backbone features (keyed by the generator), and the CLI that turns it on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from grmg.cli import main as cli_main
from grmg.datasets import PolicyDataset
from grmg.episodes import read_episode
from grmg.generation import GenerateConfig, generate
from grmg.goalgen import GoalGenerator
from grmg.goalgen.config import get_config as goalgen_config
from grmg.goalgen.model import GoalDiffusion
from grmg.images import resize_square
from grmg.policy import Policy, get_config
from grmg.policy.backbone import load_backbone
from grmg.policy.features import FeatureCache, FeatureWindows, copy_jitters, encode, episode_seed
from grmg.policy.generated_goals import (
    LAG,
    STRIDE,
    GeneratedGoalCache,
    GeneratedGoalWindows,
    generation_frames,
    goal_index,
)
from grmg.policy.train_task import data_config
from grmg.pretrained import resolve

LITE = get_config("tiny-lite0")  # the smallest policy with the frozen backbone


def untrained_generator(seed: int) -> GoalGenerator:
    """A real goal generator with random weights: its goals are noise, but cached and served like any."""
    torch.manual_seed(seed)
    return GoalGenerator(GoalDiffusion(goalgen_config("tiny")), device="cpu")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> Path:
    """One drawer and one lift demonstration at 32 px."""
    out = tmp_path_factory.mktemp("recordings")
    generate(GenerateConfig(out=out, episodes=2, tasks=("open_drawer", "lift_red_block"), image_size=32))
    return out


def test_a_window_gets_a_goal_generated_0_to_lag_minus_1_steps_before_its_anchor() -> None:
    rng = np.random.RandomState(0)
    for anchor in range(30):
        frames = {STRIDE * goal_index(anchor, rng) for _ in range(200)}
        expected = {g for g in range(0, anchor + 1, STRIDE) if anchor - g < LAG}
        assert frames == expected, anchor
    assert list(generation_frames(10)) == [0, 3, 6, 9]


def test_generated_goals_are_cached_per_generator_and_served_in_the_cameras_copy(recordings: Path, tmp_path) -> None:
    torch.set_num_threads(1)
    windows = PolicyDataset.from_folder(recordings, config=data_config(LITE))
    cache = FeatureCache(tmp_path / "f", LITE)
    features = FeatureWindows(windows, cache)
    generator = untrained_generator(0)
    generated = GeneratedGoalCache(cache, generator)
    ep = windows.episodes[0]
    goals = generated.load(ep.path, ep.meta, ep.length)
    # The cached rows are the generator's goals from every STRIDE-th frame, jittered like the cameras, encoded.
    frames = generation_frames(ep.length)
    static = read_episode(ep.path).images["static"][frames]
    made = generator.generate(
        static, ep.meta.instruction, [(f + 1) / ep.length for f in frames], seed=episode_seed(ep.meta)
    )
    made = np.stack([resize_square(g, LITE.goal_size) for g in made])
    backbone = load_backbone(LITE.backbone)
    for copy, jitter in enumerate(copy_jitters(ep.meta, LITE.feature_copies)):
        np.testing.assert_allclose(goals[copy], encode(backbone, jitter.apply(made)), atol=2e-3)
    # Another generator's goals go to another file; this one's are computed once.
    other = GeneratedGoalCache(cache, untrained_generator(1))
    assert other.path(ep.meta, ep.length) != generated.path(ep.meta, ep.length)
    stamp = generated.path(ep.meta, ep.length).stat().st_mtime_ns
    generated.load(ep.path, ep.meta, ep.length)
    assert generated.path(ep.meta, ep.length).stat().st_mtime_ns == stamp

    served = GeneratedGoalWindows(features, generated, share=0.5)
    kinds = []
    for i in range(len(served)):
        np.random.seed(i)
        sample = served[i]
        e = int(windows.index[i][0])
        real = features.features[e]["goal"][sample["copy"], sample["goal_frame"]]
        if sample["goal_generated"]:
            rows = {
                STRIDE * j
                for j in range(served.goals[e].shape[1])
                if np.array_equal(sample["goal"], served.goals[e][sample["copy"], j])
            }
            assert rows and all(0 <= sample["anchor"] - g < LAG for g in rows)
        else:
            assert np.array_equal(sample["goal"], real)
        kinds.append(sample["goal_generated"])
    assert 0.3 < np.mean(kinds) < 0.7
    with pytest.raises(ValueError, match="share of generated goals"):
        GeneratedGoalWindows(features, generated, share=0.0)


def test_cli_trains_on_generated_goals_only_when_asked(recordings: Path, tmp_path: Path, capsys) -> None:
    torch.set_num_threads(1)
    base = [
        "train",
        "policy",
        "--data",
        str(recordings),
        "--config",
        "tiny-lite0",
        "--steps",
        "2",
        "--batch-size",
        "2",
        "--quiet",
    ]
    with pytest.raises(SystemExit, match="--goalgen makes the goals of --set generated_goals"):
        cli_main([*base, "--out", str(tmp_path / "a"), "--goalgen", "default"])
    with pytest.raises(SystemExit, match="generated_goals needs a backbone"):
        cli_main([*base, "--out", str(tmp_path / "b"), "--config", "tiny", "--set", "generated_goals=0.5"])
    assert cli_main([*base, "--out", str(tmp_path / "c"), "--set", "generated_goals=1", "--goalgen", "default"]) == 0
    assert Policy.load(tmp_path / "c").config.generated_goals == 1.0
    shipped = GoalGenerator.from_checkpoint(resolve("default", "goalgen"))
    written = list((recordings / ".cache" / "features").rglob(f"*.generated-{shipped.fingerprint}.*.npy"))
    assert len(written) == 2  # one file per episode, named by the generator that made them
