"""benchmarks/report.py's paths: a committed result records no machine's layout, whatever folders a
script was given (inside the checkout, under the home folder, anywhere else)."""

from __future__ import annotations

import json
import sys
from argparse import Namespace
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import report  # noqa: E402


def test_shown_paths_are_relative_home_or_a_name() -> None:
    assert report.shown(BENCHMARKS / "results" / "x.json") == "benchmarks/results/x.json"
    assert report.shown(Path.home() / ".cache" / "venv") == "~/.cache/venv"
    assert report.shown("runs/policy") == "runs/policy"  # already relative: as given
    outside = Path("/nonexistent-root/runs/policy_abc")
    assert report.shown(outside) == "policy_abc"


def test_portable_rewrites_every_path_inside_the_given_folders() -> None:
    work = Path("/nonexistent-root/experiments-work")
    data = {
        "work": str(work),
        "steps": [{"command": ["grmg", "train", "--out", f"{work}/runs/policy-s0"], "wall_s": 1.0}],
        "topic": "/camera/static",  # not a path inside a folder: kept
        "sibling": f"{work}-other/x",  # a different folder that merely shares the prefix
        "instructions": str(BENCHMARKS / "studies" / "experiments" / "unseen_instructions.json"),
    }
    out = report.portable(data, work)
    assert out["work"] == "experiments-work"
    assert out["steps"][0]["command"][3] == "experiments-work/runs/policy-s0"
    assert out["topic"] == "/camera/static" and out["sibling"] == data["sibling"]
    assert out["instructions"] == "benchmarks/studies/experiments/unseen_instructions.json"  # in the checkout


def test_settings_and_save_record_no_absolute_path(tmp_path: Path) -> None:
    args = Namespace(policy="default", data=str(tmp_path / "data"), out=tmp_path / "out", seeds=3)
    settings = report.settings(args)
    shown = {"data": report.shown(tmp_path / "data"), "out": report.shown(tmp_path / "out")}
    assert settings == {"policy": "default", **shown, "seeds": 3}
    assert not any(str(v).startswith("/") for v in settings.values())
    report.save(tmp_path / "result", "# t\n", {"run": str(tmp_path / "runs" / "a")}, folders=(tmp_path,))
    saved = json.loads((tmp_path / "result.json").read_text())
    assert saved == {"run": f"{report.shown(tmp_path)}/runs/a"} and str(tmp_path) not in json.dumps(saved)


def test_instruction_neighbours_finds_a_training_phrasing_itself_and_flags_another_task() -> None:
    sys.path.insert(0, str(BENCHMARKS / "studies"))
    from instruction_neighbours import neighbours

    from grmg.sim.tasks import TASKS

    own = TASKS["open_drawer"].instructions[0]
    rows = neighbours({"open_drawer": own, "close_drawer": own})  # the second: another task's very words
    assert rows[0]["nearest"] == own and rows[0]["nearest_task"] == "open_drawer"
    assert rows[0]["cosine"] == rows[0]["own_task_cosine"] == 1.0
    assert rows[1]["nearest_task"] == "open_drawer" and rows[1]["own_task_cosine"] < rows[1]["cosine"]
