"""CALVIN-style chain evaluation and the command line."""

import json
import subprocess
import sys

import numpy as np
import pytest

from grmg.agents.baselines import RandomAgent, ReplayAgent
from grmg.evaluation.chain import ChainResult
from grmg.evaluation.chains import evaluate, summarise
from grmg.evaluation.tasks import evaluate_tasks
from grmg.sim.env import EnvConfig
from grmg.sim.expert import ExpertAgent
from grmg.sim.runner import SubtaskResult
from grmg.sim.tasks import TASKS


def _chain(successes: list[bool]) -> ChainResult:
    return ChainResult(0, ["a"] * 5, [SubtaskResult("a", "x", s, 1) for s in successes])


def test_summary_counts_tasks_in_a_row():
    results = [_chain([True] * 5), _chain([True, True, False]), _chain([False]), _chain([True, False])]
    rates, avg_len, per_task = summarise(results)
    assert rates == [0.75, 0.5, 0.25, 0.25, 0.25]
    assert avg_len == (5 + 2 + 0 + 1) / 4
    assert per_task["a"]["attempts"] == 11 and per_task["a"]["successes"] == 8


def test_expert_chains_on_held_out_variant():
    report = evaluate(ExpertAgent, variant="D", chains=4, seed=0, progress=False)
    assert len(report.success_rates) == 5
    assert all(a >= b for a, b in zip(report.success_rates, report.success_rates[1:], strict=False))
    assert report.avg_len == np.mean([r.completed for r in report.results])
    assert report.avg_len >= 4.0
    for r in report.results:
        assert len(r.tasks) == 5 and all(t in TASKS for t in r.tasks)
        # the next task is only given after the previous one succeeded
        assert all(s.success for s in r.subtasks[:-1])
    # same seed, same chains: evaluation is reproducible and agents face the same sequences
    again = evaluate(RandomAgent, variant="D", chains=4, seed=0, progress=False, max_steps=20)
    assert [r.tasks for r in again.results] == [r.tasks for r in report.results]
    assert again.avg_len < report.avg_len


def test_cli_help_lists_subcommands():
    out = subprocess.run([sys.executable, "-m", "grmg.cli", "--help"], capture_output=True, text=True, check=True)
    for cmd in ("workbench", "tasks", "eval", "render"):
        assert cmd in out.stdout


def test_cli_tasks_json():
    out = subprocess.run(
        [sys.executable, "-m", "grmg.cli", "tasks", "--json"], capture_output=True, text=True, check=True
    )
    tasks = json.loads(out.stdout)
    assert len(tasks) == len(TASKS) >= 14
    assert all(len(t["instructions"]) >= 3 for t in tasks)


def test_cli_eval_json():
    cmd = [sys.executable, "-m", "grmg.cli", "eval", "--agent", "expert", "--variant", "D", "--chains", "2", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    data = json.loads(out.stdout)
    assert len(data["success_rates"]) == 5 and 0 <= data["avg_len"] <= 5
    assert data["variant"] == "D" and data["chains"] == 2


def test_cli_rejects_bad_variant():
    cmd = [sys.executable, "-m", "grmg.cli", "eval", "--variant", "Z", "--chains", "1"]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode != 0 and "unknown scene variant 'Z'" in out.stderr


SOME = ["open_drawer", "turn_on_light", "unstack_blocks"]


def test_single_tasks_from_the_same_feasible_resets_for_every_agent():
    expert = evaluate_tasks(ExpertAgent, variant="A", resets=2, seed=5, tasks=SOME, progress=False)
    assert list(expert.per_task) == SOME
    assert all(v["attempts"] == 2 for v in expert.per_task.values())
    assert expert.mean_task_success == np.mean([v["rate"] for v in expert.per_task.values()]) == 1.0
    floor = evaluate_tasks(RandomAgent, variant="A", resets=2, seed=5, tasks=SOME, progress=False, max_steps=15)
    assert [(a.task, a.seed) for a in floor.attempts] == [(a.task, a.seed) for a in expert.attempts]
    assert floor.mean_task_success < expert.mean_task_success
    assert {"per_task", "mean_task_success"} <= set(floor.to_json())


def test_a_simulator_config_of_another_variant_than_the_report_names_is_refused():
    # the report would name D and run on A, and pair with D's resets
    with pytest.raises(ValueError, match=r"variant 'D' but env_config\.variant 'A'"):
        evaluate_tasks(ExpertAgent, variant="D", resets=1, tasks=SOME[:1], env_config=EnvConfig("A"), progress=False)
    with pytest.raises(ValueError, match=r"variant 'D' but env_config\.variant 'B'"):
        evaluate(ExpertAgent, variant="D", chains=1, env_config=EnvConfig("B", render=False), progress=False)
    report = evaluate_tasks(
        ExpertAgent, variant="A", resets=1, tasks=SOME[:1], env_config=EnvConfig("A", render=False), progress=False
    )
    assert report.variant == "A" and report.mean_task_success == 1.0


def test_single_tasks_in_two_workers_equal_one_process():
    one = evaluate_tasks(ReplayAgent, variant="B", resets=2, seed=3, tasks=SOME[:2], progress=False, max_steps=40)
    two = evaluate_tasks(
        ReplayAgent, variant="B", resets=2, seed=3, tasks=SOME[:2], progress=False, max_steps=40, workers=2
    )
    assert one.to_json()["attempts"] == two.to_json()["attempts"] and one.per_task == two.per_task


def test_replay_plays_another_resets_demonstration_open_loop(env_cache):
    env = env_cache("A")
    task = TASKS["open_drawer"]
    a, b = ReplayAgent(4), ReplayAgent(4)
    a.start_task(task, "open the drawer", env)
    b.start_task(task, "open the drawer", env)
    assert len(a.actions) > 3 and all(np.array_equal(x, y) for x, y in zip(a.actions, b.actions, strict=True))
    env.reset(123)
    obs = env.observe(render=False)
    played = [a.act(obs) for _ in range(len(a.actions) + 2)]  # the same actions whatever it sees
    assert all(np.array_equal(p, q) for p, q in zip(played, b.actions, strict=False))
    assert np.array_equal(played[-1][:6], np.zeros(6)) and played[-1][6] == b.actions[-1][6]  # then holds still


def test_chains_restricted_to_listed_tasks():
    drawer_and_lamp = ["open_drawer", "close_drawer", "turn_on_light", "turn_off_light"]
    report = evaluate(RandomAgent, variant="A", chains=3, seed=0, progress=False, max_steps=5, tasks=drawer_and_lamp)
    assert all(len(r.tasks) == 5 and set(r.tasks) <= set(drawer_and_lamp) for r in report.results)


def test_cli_eval_tasks_json_and_bad_task_names():
    cmd = [sys.executable, "-m", "grmg.cli", "eval", "--mode", "tasks", "--agent", "random", "--variant", "A"]
    out = subprocess.run([*cmd, "--resets", "1", "--tasks", "open_drawer", "--max-steps", "5", "--json", "--quiet"],
                         capture_output=True, text=True, check=True)  # fmt: skip
    data = json.loads(out.stdout)
    assert data["per_task"]["open_drawer"]["attempts"] == 1 and 0 <= data["mean_task_success"] <= 1
    bad = subprocess.run([*cmd, "--tasks", "open_drawer,fly"], capture_output=True, text=True)
    assert bad.returncode != 0 and "unknown task(s) ['fly'] in --tasks" in bad.stderr
