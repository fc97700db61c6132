"""The experiments' shared report code (benchmarks/studies/experiments/lab.py) on real chain reports: a few
short scripted-expert and random chains, no training."""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "studies" / "experiments"))
import lab
import tables

from grmg.agents.baselines import RandomAgent
from grmg.evaluation.chains import evaluate
from grmg.sim.env import EnvConfig
from grmg.sim.expert import ExpertAgent


def _report(make_agent, max_steps: int) -> dict:
    env = EnvConfig(variant="D", image_size=64, render=False)
    data = evaluate(make_agent, chains=4, seed=3, max_steps=max_steps, env_config=env, progress=False).to_json()
    return data


@pytest.fixture(scope="module")
def reports() -> dict[str, dict]:
    # 25 steps per subtask: the expert finishes some subtasks and runs out of time on others.
    return {"hurried expert": _report(ExpertAgent, 25), "random": _report(RandomAgent, 20)}


def test_chain_se_is_the_standard_error_of_the_chains_lengths(reports) -> None:
    report = reports["hurried expert"]
    lengths = [r["completed"] for r in report["results"]]
    assert statistics.fmean(lengths) == pytest.approx(report["avg_len"])
    assert tables.chain_se(report) == pytest.approx(statistics.pstdev(lengths) / math.sqrt(len(lengths)))


def test_tables_and_ordering(reports) -> None:
    rows = tables.chain_rows({k: [v] for k, v in reports.items()}, {"random": 0.5})
    assert [r[0] for r in rows] == ["hurried expert", "random"]
    assert rows[0][6].startswith(f"{reports['hurried expert']['avg_len']:.2f} ± ")
    assert rows[1][7] == "0.50" and rows[0][7] == ""

    def report(**full: float) -> dict:
        return {"generated": {"full": full}}

    goals = tables.goal_rows({"g": [report(mse=10.0, psnr=20.0, ssim=0.5), report(mse=20.0, psnr=22.0, ssim=0.7)]})
    assert goals == [["g", "15.0 ± 7.1", "21.00 ± 1.41", "0.600 ± 0.141"]]
    two = {
        "a": [report(psnr=20.0, ssim=0.6), report(psnr=21.0, ssim=0.5)],
        tables.COPY: [report(psnr=19.0, ssim=0.7), report(psnr=22.0, ssim=0.7)],
    }
    assert tables.paired(two, "a", tables.COPY).endswith("PSNR +1.00, -1.00 dB, SSIM -0.100, -0.200")
    assert tables.versus_copy(two).startswith("a does not beat copying the current frame (PSNR 20.50 vs 20.50")
    assert "It matches" in tables.ordering({"a": 2.0, "b": 1.0}, ["a", "b"])
    assert "does not match" in tables.ordering({"a": 1.0, "b": 2.0}, ["a", "b"])
    assert "cannot show" in tables.ordering({"a": 0.0, "b": 0.0}, ["a", "b"])


def test_write_saves_markdown_and_json_with_settings_and_steps(reports, tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")
    args = argparse.Namespace(scale="tiny", seeds=2, workers=1, work=tmp_path / "work")
    x = lab.Lab("probe", args)
    x.steps.append({"label": "data full seed 0", "wall_s": 12.0, "reused": True, "command": ["grmg", "data"]})
    table = tables.chain_table({k: [v] for k, v in reports.items()}, {})
    sizes = {0: {"train (A-C)": {"full": {"episodes": 200, "frames": 12345}}}}
    x.write("Probe", [table], {"data": sizes, "results": reports})
    md = (tmp_path / "results" / "probe.md").read_text()
    assert "| hurried expert |" in md and "data full seed 0" in md and "seeds [0, 1]" in md
    assert "Data, seed 0: train (A-C) 200 full episodes / 12,345 frames." in md
    saved = json.loads((tmp_path / "results" / "probe.json").read_text())
    assert saved["settings"]["scale"] == "tiny" and saved["settings"]["chains"] == 10
    assert saved["results"]["random"]["avg_len"] == reports["random"]["avg_len"]
    assert saved["steps"][0]["reused"] and saved["wall_s"]["all_steps"] == 12.0
