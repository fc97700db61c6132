"""benchmarks/studies/agent_tasks.py runs a row as the `grmg eval` command it prints: with --tasks
and --seed, the report holds only those tasks, from those seeds, and says so in its title."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

STUDY = Path(__file__).resolve().parents[1] / "benchmarks" / "studies" / "agent_tasks.py"


def test_a_row_runs_only_the_given_tasks_from_the_given_seed(tmp_path: Path) -> None:
    out = tmp_path / "study"
    args = ["--agents", "expert", "--variants", "A", "--tasks", "turn_on_light,lift_red_block", "--resets", "2"]
    args += ["--seed", "5", "--chains", "0", "--workers", "1", "--work", str(tmp_path / "work"), "--out", str(out)]
    subprocess.run([sys.executable, str(STUDY), *args], check=True, capture_output=True)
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
