"""CALVIN-style chain evaluation and the command line."""

import json
import subprocess
import sys

import numpy as np

from grmg.agents.baselines import RandomAgent
from grmg.evaluation.chain import ChainResult
from grmg.evaluation.chains import evaluate, summarise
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
