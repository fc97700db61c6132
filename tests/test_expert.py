"""The scripted expert succeeds on every task and variant; play mode chains tasks."""

import itertools

import numpy as np
import pytest

from grmg.sim.demos import SetupFailed, demonstrate
from grmg.sim.env import TabletopEnv
from grmg.sim.expert import ExpertAgent
from grmg.sim.play import play
from grmg.sim.runner import run_subtask
from grmg.sim.tasks import TASKS, facts_from_world, feasible_tasks
from grmg.sim.variants import VARIANTS
from grmg.sim.world import drawer_state


@pytest.mark.parametrize("name", list(TASKS))
def test_expert_solves_task_from_random_resets(env_cache, name):
    """Three seeds on each of two variants (A for training, D held out); the full table over
    every variant with many seeds is benchmarks/studies/expert_success.py."""
    attempts = successes = 0
    for variant in ("A", "D"):
        env = env_cache(variant)
        for seed in range(100, 110):
            try:
                result = demonstrate(env, TASKS[name], seed)
            except SetupFailed:
                continue
            attempts += 1
            successes += int(result.success)
            if attempts % 3 == 0:
                break
    assert attempts == 6, f"only {attempts} feasible starts for {name}"
    assert successes == attempts, f"{name}: {successes}/{attempts}"


def test_expert_only_acts_through_valid_actions(env_cache):
    env = env_cache("B")
    actions = []
    result = demonstrate(env, TASKS["place_green_block_in_drawer"], 3, on_step=lambda obs, a: actions.append(a))
    assert result.success and len(actions) == result.steps
    a = np.array(actions)
    assert a.shape[1] == 7 and np.all(np.isfinite(a))
    assert np.all((a[:, 6] >= 0) & (a[:, 6] <= 1))


def test_demonstrations_vary_from_the_same_start(env_cache):
    """Same scene, different expert RNG: different speed, approach and pauses, both succeed."""
    env = env_cache("A")
    env.reset(5)
    start = env.get_state()
    task = TASKS["close_drawer"] if drawer_state(env.world_state()) == "open" else TASKS["open_drawer"]
    paths = []
    for expert_seed in (1, 2):
        env.set_state(start)
        ee: list[np.ndarray] = []
        r = run_subtask(env, ExpertAgent(expert_seed), task, on_step=lambda obs, a, ee=ee: ee.append(obs.ee_pos))
        assert r.success
        paths.append(np.array(ee))
    n = min(len(p) for p in paths)
    assert len(paths[0]) != len(paths[1]) or np.abs(paths[0][:n] - paths[1][:n]).max() > 0.01


def test_play_chains_feasible_tasks_back_to_back(env_cache):
    env = env_cache("C")
    env.reset(7)
    frames = []
    segments = play(env, n_tasks=6, seed=7, on_step=lambda obs, a: frames.append(a))
    assert len(segments) == 6
    assert sum(s.result.steps for s in segments) == len(frames)
    starts = [s.start_step for s in segments]
    assert starts == sorted(starts) and starts[0] == 0
    assert all(a.result.task != b.result.task for a, b in itertools.pairwise(segments))
    assert sum(s.result.success for s in segments) >= 5


def test_every_variant_builds_and_resets(env_cache):
    for v in VARIANTS:
        env: TabletopEnv = env_cache(v)
        env.reset(0)
        assert feasible_tasks(facts_from_world(env.world_state()))
