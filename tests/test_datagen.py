"""`grmg data generate`: real expert episodes written, read back with the episode reader, and checked
field by field for every annotation, the hand, play, determinism and the command line's errors."""

import itertools
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from _signals import default_sigint

from grmg.cli import main
from grmg.episodes import read_episode
from grmg.generation import GenerateConfig, GenerationError, generate, plan_episode, policy_recipe
from grmg.sim.perturb import ActionNoise
from grmg.sim.tasks import TASKS

FAST_TASKS = ("open_drawer", "turn_on_light", "lift_red_block")
SIZE = 32


def _generate(folder: Path, **options) -> list:
    config = GenerateConfig(out=folder, image_size=SIZE, **options)
    report = generate(config)
    assert report.episodes == config.episodes == len(report.paths)
    episodes = [read_episode(p) for p in report.paths]
    assert report.frames == sum(len(e) for e in episodes)
    return episodes


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    folder = tmp_path_factory.mktemp("full")
    return folder, _generate(folder, episodes=3, tasks=FAST_TASKS, variants=("A", "B"), seed=5)


def test_full_episodes_carry_task_text_actions_and_success(full):
    folder, episodes = full
    config = GenerateConfig(out=folder, episodes=3, tasks=FAST_TASKS, variants=("A", "B"), seed=5)
    for i, e in enumerate(episodes):
        m, plan = e.meta, plan_episode(config, i)
        assert (m.task, m.variant) == (plan.task, plan.variant) == (FAST_TASKS[i], "ABA"[i])
        assert m.instruction in TASKS[m.task].instructions
        assert (m.annotation, m.embodiment, m.source, m.control_hz, m.success) == ("full", "arm", "expert", 10.0, True)
        assert isinstance(m.seed, int) and not m.recovered
        assert len(e) > 3 and e.images["static"].shape == (len(e), SIZE, SIZE, 3)
        assert e.actions is not None and e.actions.shape == (len(e), 7)
        assert np.abs(e.states[:, 8:]).sum() > 0  # the arm's joints
        # the last frame is the goal state, held still with the gripper as last commanded
        np.testing.assert_array_equal(e.actions[-1, :6], np.zeros(6))
        assert e.actions[-1, 6] == e.actions[-2, 6]
    assert len(list(folder.iterdir())) == 3  # no partial files left behind


def test_same_seed_gives_identical_episodes(full, tmp_path):
    _, first = full
    again = _generate(tmp_path, episodes=3, tasks=FAST_TASKS, variants=("A", "B"), seed=5)
    other = _generate(tmp_path / "other", episodes=1, tasks=FAST_TASKS, variants=("A", "B"), seed=6)
    for a, b in zip(first, again, strict=True):
        assert a.meta.with_(id="x", created=b.meta.created) == b.meta.with_(id="x")
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.actions, b.actions)
        for cam in a.images:
            np.testing.assert_array_equal(a.images[cam], b.images[cam])
    assert other[0].meta.seed != first[0].meta.seed


def test_action_noise_perturbs_what_is_executed_and_records_the_experts_actions(full, tmp_path):
    """DART: the arm is pushed off the expert's path, the expert's corrections are what is stored."""
    _, clean = full
    noisy = _generate(tmp_path, episodes=3, tasks=FAST_TASKS, variants=("A", "B"), seed=5, action_noise=0.02)
    same_reset = [(a, b) for a, b in zip(clean, noisy, strict=True) if a.meta.seed == b.meta.seed]
    assert same_reset  # (a pushed demonstration that fails is retried from the next seed, like any other)
    for a, b in same_reset:
        assert b.meta.success and b.meta.task == a.meta.task
        np.testing.assert_array_equal(a.states[0], b.states[0])  # the same reset
        n = min(len(a), len(b))
        assert not np.allclose(a.states[:n, :3], b.states[:n, :3], atol=1e-3)  # then off the clean path
    for b in noisy:  # the recorded actions are the expert's: its moves saturate at its speed, pushes would not
        assert np.abs(b.actions[:, :3]).max() <= 0.045 + 1e-6
    again = _generate(tmp_path / "again", episodes=1, tasks=FAST_TASKS, variants=("A", "B"), seed=5, action_noise=0.02)
    np.testing.assert_array_equal(again[0].states, noisy[0].states)  # the noise derives from the seed


def test_action_noise_comes_in_pushes_of_the_asked_size_and_leaves_the_gripper() -> None:
    noise = ActionNoise(0.01, np.random.default_rng(0))
    action = np.array([0.01, 0, 0, 0, 0, 0, 1.0])
    drawn = np.array([noise(action) - action for _ in range(4000)])
    assert np.all(drawn[:, 3:] == 0)  # rotation and gripper untouched
    pushed = np.any(drawn[:, :3] != 0, axis=1)
    assert 0.1 < pushed.mean() < 0.35  # pushes now and then, not noise on every step
    assert 0.008 < drawn[pushed, :3].std() < 0.012
    starts = np.flatnonzero(pushed[1:] & ~pushed[:-1]) + 1
    assert all(np.array_equal(drawn[i], drawn[i + 2]) for i in starts[:-1])  # one offset for a whole push
    with pytest.raises(ValueError, match="finite std >= 0"):
        ActionNoise(-1.0, np.random.default_rng(0))


def test_no_text_and_no_action_keep_what_their_annotation_says(tmp_path):
    no_text = _generate(tmp_path / "t", episodes=2, tasks=FAST_TASKS, annotation="no_text")
    for e in no_text:
        assert e.meta.annotation == "no_text" and e.meta.instruction == "" and e.meta.task in FAST_TASKS
        assert e.actions is not None and e.actions.shape == (len(e), 7)
    no_action = _generate(tmp_path / "a", episodes=2, tasks=FAST_TASKS, annotation="no_action")
    for e in no_action:
        assert e.meta.annotation == "no_action" and e.meta.instruction in TASKS[e.meta.task].instructions
        assert e.actions is None and e.states.shape == (len(e), 15) and e.meta.embodiment == "arm"


def test_hand_episodes_have_no_actions_and_no_arm_joints(tmp_path):
    episodes = _generate(tmp_path, episodes=2, tasks=("turn_on_light", "lift_green_block"), embodiment="hand")
    for e in episodes:
        m = e.meta
        assert (m.embodiment, m.annotation, m.source, m.success) == ("hand", "no_action", "expert", True)
        assert m.instruction in TASKS[m.task].instructions
        assert e.actions is None and len(e) > 3
        np.testing.assert_array_equal(e.states[:, 8:], 0.0)  # Observation.joints is zeros(7) for the hand
        assert np.ptp(e.states[:, :3], axis=0).max() > 0.05  # but the EE moved


def test_play_episodes_chain_tasks_without_labels(tmp_path):
    (e,) = _generate(tmp_path, episodes=1, play=True, play_tasks=2, variants=("C",))
    m = e.meta
    assert (m.annotation, m.source, m.instruction, m.task) == ("no_text", "play", "", "")
    assert (m.variant, m.success) == ("C", None)
    assert e.actions is not None and len(e) > 20


def test_chain_episodes_are_labelled_tasks_that_start_where_the_last_ended(tmp_path):
    config = GenerateConfig(out=tmp_path, episodes=1, chains=True, chain_length=3, variants=("B",), image_size=SIZE)
    report = generate(config)
    assert report.done == 1 and report.episodes == len(report.paths) == 3
    episodes = [read_episode(p) for p in sorted(report.paths)]
    for e in episodes:
        m = e.meta
        assert (m.annotation, m.source, m.variant, m.success) == ("full", "play", "B", True)
        assert m.instruction in TASKS[m.task].instructions and e.actions is not None
    for before, after in itertools.pairwise(episodes):
        assert after.meta.task != before.meta.task  # a chain never repeats a task back to back
        # the next task's first frame is the previous task's final (goal) state
        np.testing.assert_allclose(after.states[0], before.states[-1], atol=1e-9)


def _keys(folder: Path) -> Counter:
    metas = [read_episode(p).meta for p in folder.glob("*.mcap")]
    return Counter((m.seed, m.task, m.variant, m.annotation, m.embodiment, m.source) for m in metas)


def test_a_second_run_with_the_same_seed_skips_what_is_there(tmp_path, capsys):
    args = ["data", "generate", "--out", str(tmp_path), "--tasks", ",".join(FAST_TASKS), "--seed", "5"]
    args += ["--image-size", str(SIZE)]
    assert main([*args, "--episodes", "2"]) == 0
    assert "skipped" not in capsys.readouterr().out
    first = _keys(tmp_path)
    assert main([*args, "--episodes", "3", "--quiet"]) == 0  # the same two, and one more
    out, err = capsys.readouterr()
    assert err == ""  # --quiet: no bar
    assert "wrote 1 episodes" in out and "skipped 2 episodes already in" in out
    keys = _keys(tmp_path)
    assert sum(keys.values()) == 3 and set(keys.values()) == {1} and first.keys() < keys.keys()
    other = generate(GenerateConfig(out=tmp_path, episodes=1, tasks=FAST_TASKS, seed=5, annotation="no_text",
                                    image_size=SIZE))  # fmt: skip
    assert (other.episodes, other.skipped) == (1, 0)  # another annotation is another episode


def test_a_chain_continues_past_the_tasks_already_in_the_folder(tmp_path):
    config = GenerateConfig(out=tmp_path, episodes=1, chains=True, chain_length=3, variants=("B",), image_size=SIZE)
    first = sorted(generate(config).paths)
    recorded = _keys(tmp_path)
    first[-1].unlink()  # as if interrupted before the last task was saved
    again = generate(config)
    assert (again.skipped, again.episodes) == (2, 1)
    (last,) = again.paths
    assert _keys(tmp_path) == recorded  # the missing task again, nothing twice
    # acted out unrecorded, the skipped tasks led to the same state: the new episode starts where they ended
    np.testing.assert_allclose(read_episode(last).states[0], read_episode(first[1]).states[-1], atol=1e-9)


def test_failures_are_retried_or_kept_on_request(tmp_path):
    with pytest.raises(GenerationError, match="lift_red_block on variant A"):
        generate(GenerateConfig(tmp_path / "x", 1, tasks=("lift_red_block",), image_size=SIZE, max_steps=3))
    assert list((tmp_path / "x").iterdir()) == []  # every failed attempt was discarded
    (kept,) = _generate(tmp_path / "k", episodes=1, tasks=("lift_red_block",), max_steps=3, keep_failures=True)
    assert kept.meta.success is False and len(kept) == 4  # three steps and the final state


def test_tasks_and_variants_cycle_evenly():
    config = GenerateConfig(out=Path("unused"), episodes=60).resolved()
    pairs = Counter((p.task, p.variant) for p in (plan_episode(config, i) for i in range(60)))
    assert len(pairs) == 60 and set(pairs.values()) == {1}  # every task on every variant once
    four = GenerateConfig(out=Path("unused"), episodes=8, tasks=FAST_TASKS[:2], variants=tuple("ABCD")).resolved()
    assert len({(p.task, p.variant) for p in (plan_episode(four, i) for i in range(8))}) == 8


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--tasks", "open_drawer,fly"], "unknown task(s) ['fly']; valid tasks: open_drawer, close_drawer"),
        (["--variants", "A,E"], "unknown variant(s) ['E']; valid variants: A, B, C, D"),
        (["--embodiment", "hand", "--annotation", "full"], "hand stores no actions: the annotation must be no_action"),
        (["--play", "--annotation", "full"], "--play episodes are unlabelled"),
        (["--play", "--embodiment", "hand"], "neither"),
        (["--play", "--tasks", "open_drawer"], "--tasks does not apply to --play"),
        (["--chains", "--play"], "--chains records labelled arm episodes"),
        (["--chains", "--tasks", "open_drawer"], "--tasks does not apply to --chains"),
        (["--episodes", "0"], "--episodes must be at least 1"),
        (["--chains", "--action-noise", "0.01"], "--action-noise perturbs single-task arm demonstrations"),
        (["--action-noise", "0.5"], "--action-noise must be 0..0.05 m per step; got 0.5"),
    ],
)
def test_cli_rejects_bad_options_clearly(tmp_path, args, message):
    argv = ["data", "generate", "--out", str(tmp_path / "out"), "--episodes", "1", *args]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert message in str(exc.value)
    assert not (tmp_path / "out").exists()


def test_cli_requires_out(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["data", "generate", "--episodes", "1"])
    assert exc.value.code == 2 and "--out" in capsys.readouterr().err


def test_ctrl_c_leaves_only_complete_episodes(tmp_path):
    """A real Ctrl-C (SIGINT) to the command while it writes long play episodes."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(Path(__file__).parents[1])}
    cmd = [sys.executable, "-m", "grmg.cli", "data", "generate", "--out", str(tmp_path), "--episodes", "20"]
    proc = subprocess.Popen(
        [*cmd, "--play", "--play-tasks", "8", "--image-size", str(SIZE)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        preexec_fn=default_sigint,
    )
    deadline = time.monotonic() + 600  # a guard against a hang, not a speed requirement: busy machines are slow
    while not list(tmp_path.glob("*.mcap")) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)  # into the next episode
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in out
    assert not list(tmp_path.glob("*.partial"))
    written = sorted(tmp_path.glob("*.mcap"))
    assert 1 <= len(written) < 20
    assert all(read_episode(p).meta.source == "play" for p in written)


def test_policy_recipe_covers_every_task_and_reproduces_the_shipped_seeds(tmp_path):
    stages = policy_recipe(tmp_path, seed=1000)
    assert [c.seed for c in stages] == [1000, 2000, 3100, 3200]  # the shipped training set's seeds
    assert stages[0].episodes == 50 * len(TASKS) and stages[1].chains and stages[1].episodes == 210
    assert set(stages[2].tasks) == {t for t in TASKS if t.startswith("push_")}
    small = policy_recipe(tmp_path, scale=0.02)
    assert all(c.episodes >= 1 for c in small) and sum(c.episodes for c in small) < 60
    for config in stages:
        config.resolved()  # every stage is a valid configuration


@pytest.mark.parametrize(
    ("args", "message"),
    [(["--recipe", "policy", "--episodes", "3"], "drop --episodes"), ([], "give --episodes N (or --recipe policy)")],
)
def test_cli_recipe_or_episodes(tmp_path, args, message):
    with pytest.raises(SystemExit, match=message.replace("(", r"\(").replace(")", r"\)")):
        main(["data", "generate", "--out", str(tmp_path / "out"), *args])
