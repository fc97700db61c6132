"""benchmarks/studies/agent_tasks.py runs a row as the `grmg eval` command it prints: with --tasks
and --seed, the report holds only those tasks, from those seeds, and says so in its title; a work
folder's report is reused for the same command only."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

STUDY = Path(__file__).resolve().parents[1] / "benchmarks" / "studies" / "agent_tasks.py"


def test_a_row_runs_only_the_given_tasks_from_the_given_seed(tmp_path: Path) -> None:
    out = tmp_path / "study"
    args = ["--agents", "expert", "--variants", "A", "--tasks", "turn_on_light,lift_red_block", "--resets", "2"]
    args += ["--seed", "5", "--chains", "0", "--workers", "1", "--work", str(tmp_path / "work"), "--out", str(out)]
    subprocess.run([sys.executable, str(STUDY), *args], check=True, capture_output=True)
    again = subprocess.run([sys.executable, str(STUDY), *args, "--workers", "2"], capture_output=True, text=True)
    assert again.returncode == 0  # the same command (more workers do not change a report): reused
    report = json.loads((tmp_path / "work" / "expert_tasks_A.json").read_text())
    assert [(a["task"], a["seed"]) for a in report["attempts"]] == [
        ("turn_on_light", 5),
        ("turn_on_light", 6),
        ("lift_red_block", 5),
        ("lift_red_block", 6),
    ]
    assert "--seed 5" in report["command"] and "--tasks turn_on_light,lift_red_block" in report["command"]
    table = out.with_suffix(".md").read_text()
    assert "seeds from 5" in table.splitlines()[0]
    assert "| lift_red_block | 2/2 |" in table and "push_red_block_left" not in table


def test_a_report_of_other_seeds_is_refused_not_reused(tmp_path: Path) -> None:
    work = tmp_path / "work"
    args = ["--agents", "expert", "--variants", "A", "--tasks", "turn_on_light", "--resets", "1", "--chains", "0"]
    args += ["--workers", "1", "--work", str(work), "--out", str(tmp_path / "study")]
    subprocess.run([sys.executable, str(STUDY), *args], check=True, capture_output=True)
    other = subprocess.run([sys.executable, str(STUDY), *args, "--seed", "7"], capture_output=True, text=True)
    assert other.returncode != 0
    assert "expert_tasks_A.json holds the report of another command" in other.stderr
    report = json.loads((work / "expert_tasks_A.json").read_text())
    assert [a["seed"] for a in report["attempts"]] == [0]  # the first report, left as it was


def test_two_rows_are_compared_attempt_by_attempt_on_the_same_resets() -> None:
    sys.path.insert(0, str(STUDY.parent))
    import agent_tasks
    from _task_reports import task_report

    from grmg.agents.baselines import RandomAgent
    from grmg.evaluation.tasks import outcomes, paired_difference
    from grmg.sim.expert import ExpertAgent

    names = ["turn_on_light", "lift_red_block"]
    expert = task_report(ExpertAgent, "A", names, resets=3, seed=2, max_steps=150)
    rushed = task_report(RandomAgent, "A", names, resets=3, seed=2, max_steps=30)
    d = paired_difference(expert, rushed)
    wins = [{(a["task"], a["seed"]): a["success"] for a in r["attempts"]} for r in (expert, rushed)]
    assert d["only_a"] == sum(wins[0][k] and not wins[1][k] for k in wins[0])
    assert d["only_b"] == sum(wins[1][k] and not wins[0][k] for k in wins[0])
    assert d["points"] == 100 * (d["only_a"] - d["only_b"]) / 6
    low, high = d["interval"]
    assert low <= d["points"] <= high and paired_difference(expert, rushed)["interval"] == (low, high)  # seeded
    assert paired_difference(agent_tasks.summary(expert), rushed) is None  # no per-attempt records
    # the compact record a committed table keeps pairs as the attempts do
    compact = {**agent_tasks.summary(expert), "outcomes": outcomes(expert)}
    assert paired_difference(compact, rushed) == d and len(outcomes(expert)["lift_red_block"]) == 3
    elsewhere = task_report(RandomAgent, "A", names, resets=3, seed=5, max_steps=30)
    with pytest.raises(ValueError, match=r"must share their resets .*\('A', 2, 3\) != \('A', 5, 3\)"):
        paired_difference(expert, elsewhere)
    table = "\n".join(agent_tasks.paired_lines({"grmg": {"tasks_A": expert}, "copy": {"tasks_A": rushed}}, ["A"]))
    assert f"| copy | A | {d['points']:+.1f} | {d['only_a']} | {d['only_b']} |" in table
