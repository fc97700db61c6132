"""The experiments' shared report code (benchmarks/studies/experiments/lab.py) on real chain reports: a few
short scripted-expert and random chains, no training."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import math
import os
import shutil
import signal
import statistics
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "studies" / "experiments"))
import goal_images
import lab
import no_action
import scarcity
import tables
from _task_reports import task_report
from _train_worker import ENDLESS_STEPS, ENDLESS_TOY, wait_until_logged

import grmg.pretrained
from grmg.agents.baselines import RandomAgent
from grmg.checkpoint import latest_checkpoint, step_dir
from grmg.evaluation.chains import evaluate
from grmg.evaluation.tasks import outcomes, paired_difference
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
    assert goals == [["g", "15.0 ± 7.1", "21.00 ± 1.41", "0.600 ± 0.141", "", ""]]  # no changed region
    changed = {"generated": {"full": {"mse": 1.0, "psnr": 30.0, "ssim": 0.9}, "changed": {"psnr": 18.5, "ssim": 0.4}}}
    assert tables.goal_rows({"g": [changed]})[0][4:] == ["18.50", "0.400"]
    two = {
        "a": [report(psnr=20.0, ssim=0.6), report(psnr=21.0, ssim=0.5)],
        tables.COPY: [report(psnr=19.0, ssim=0.7), report(psnr=22.0, ssim=0.7)],
    }
    assert tables.paired(two, "a", tables.COPY).endswith("PSNR +1.00, -1.00 dB, SSIM -0.100, -0.200")
    assert tables.versus_copy(two).startswith("a does not beat copying the current frame (PSNR 20.50 vs 20.50")
    assert "It matches" in tables.ordering({"a": 2.0, "b": 1.0}, ["a", "b"])
    assert "does not match" in tables.ordering({"a": 1.0, "b": 2.0}, ["a", "b"])
    assert "cannot show" in tables.ordering({"a": 0.0, "b": 0.0}, ["a", "b"])
    assert "cannot show" in tables.ordering({"a": 0.9091, "b": 0.9094}, ["a", "b"], digits=3)  # level as printed
    assert "does not match" in tables.ordering({"a": 0.9091, "b": 0.9094}, ["a", "b"], digits=4)
    assert "One row alone" in tables.ordering({"a": 1.0, "b": 2.0}, ["a"])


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


@pytest.fixture(scope="module")
def task_reports() -> dict[str, dict]:
    """Single-task reports of a hurried expert (some tasks done, some out of time) and the random agent."""
    names = ["open_drawer", "lift_red_block"]
    return {
        "hurried expert": task_report(ExpertAgent, "D", names, resets=2, seed=5, max_steps=25),
        "random": task_report(RandomAgent, "D", names, resets=2, seed=5, max_steps=10),
    }


def test_the_first_agent_is_compared_with_each_other_by_its_gap_and_spread(reports, task_reports) -> None:
    rows = {k: [v] for k, v in reports.items()}
    tasks = {k: [v] for k, v in task_reports.items()}
    gap = reports["hurried expert"]["avg_len"] - reports["random"]["avg_len"]
    se = max(tables.chain_se(r) for r in reports.values())
    text = tables.versus_first(rows, ["hurried expert", "random"], tasks)
    assert text.startswith(f"hurried expert minus random: {gap:+.2f} in average length (per seed {gap:+.2f})")
    assert f"than one standard error of the chains ({se:.2f})" in text
    points = 100 * (task_reports["hurried expert"]["mean_task_success"] - task_reports["random"]["mean_task_success"])
    d = paired_difference(task_reports["hurried expert"], task_reports["random"])
    low, high = (round(x, 1) + 0.0 for x in d["interval"])
    assert f"{points:+.1f} points of single-task success (per seed {points:+.1f} [{low:+.1f}, {high:+.1f}]; " in text
    summaries = {k: [{f: v for f, v in r.items() if f != "attempts"}] for k, r in task_reports.items()}
    assert "[" not in tables.versus_first(rows, ["hurried expert", "random"], summaries)  # nothing to pair by
    # Two seeds: the spread is the larger sd over seeds of the two rows, and the gaps are paired.
    low = {**reports["hurried expert"], "avg_len": reports["hurried expert"]["avg_len"] - 1.0}
    two = {"hurried expert": [reports["hurried expert"], low], "random": [reports["random"], reports["random"]]}
    text = tables.versus_first(two, ["hurried expert", "random"])
    assert f"per seed {gap:+.2f}, {gap - 1:+.2f}" in text and "than the seeds' spread (0.71)" in text
    assert "points" not in text


def test_a_single_task_reports_outcomes_are_kept_and_added_to_a_marker_written_without(
    task_reports, tmp_path, monkeypatch
) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    x = lab.Lab("probe", _micro(tmp_path / "w"))
    out = tmp_path / "w" / "evals" / "tasks-random-s0-0123456789.json"
    out.parent.mkdir(parents=True)
    out.write_text(json.dumps(task_reports["random"]))
    report = lab.Lab._report(out)
    assert "attempts" not in report and report["outcomes"] == outcomes(task_reports["random"])
    before = {k: v for k, v in report.items() if k != "outcomes"}
    marker = out.with_name(out.name + ".done.json")
    marker.write_text(json.dumps({"kind": "eval", "label": "tasks", "out": str(out), "report": before, "wall_s": 1}))
    assert x._reuse("tasks", out, marker)["report"] == report
    out.unlink()  # recorded elsewhere (--from-results): the report as recorded
    assert x._reuse("tasks", out, marker)["report"] == before


def test_single_task_success_gets_its_own_column(reports, task_reports) -> None:
    report = task_reports["hurried expert"]
    m = report["mean_task_success"]
    attempts = sum(v["attempts"] for v in report["per_task"].values())
    assert tables.task_cell([report]) == f"{100 * m:.1f}% ± {100 * math.sqrt(m * (1 - m) / attempts):.1f}"
    rows = tables.chain_rows({k: [v] for k, v in reports.items()}, {}, {"hurried expert": [report]})
    assert rows[0][7] == tables.task_cell([report]) and rows[1][7] == ""  # random: no single tasks given
    table = tables.chain_table({k: [v] for k, v in reports.items()}, {}, tasks={"hurried expert": [report]})
    assert "| agent | 1 | 2 | 3 | 4 | 5 | avg len | single tasks on D | paper |" in table


def test_the_shipped_scale_trains_with_the_shipped_default_flags() -> None:
    script = (Path(__file__).resolve().parents[1] / "benchmarks" / "release" / "train_default.sh").read_text()
    for flags in (lab.POLICY_RECIPE, lab.LOCATOR_RECIPE, lab.GOALGEN_RECIPE):
        assert " ".join(flags) in script
    for lr in lab.GOALGEN_LRS:
        assert f"--lr {lr}" in script
    assert (
        f"--recipe policy --seed {lab.RECIPE_SEED}" in script and f"--episodes 300 --seed {lab.RECIPE_SEED}" in script
    )


def test_only_the_shipped_scales_plain_seed_0_is_the_shipped_default(tmp_path) -> None:
    args = argparse.Namespace(scale="shipped", seeds=2, workers=1, work=tmp_path, only=None)
    x = lab.Lab("probe", args)
    recipe = x._recipe_data("full")[1]
    assert x._shipped("policy", 0, recipe, stage="finetune", text=True) == lab.SHIPPED
    assert x._shipped("goal generator", 0, recipe, progress=True) == lab.SHIPPED
    assert [st["kind"] for st in x.steps] == ["shipped", "shipped"]
    assert x._shipped("policy", 1, recipe, stage="finetune") is None
    assert x._shipped("policy", 0, recipe, text=False) is None
    assert x._shipped("policy", 0, recipe, fraction=0.1) is None
    assert x._shipped("goal generator", 0, recipe, progress=False) is None
    assert x._shipped("goal generator", 0, tmp_path / "other", progress=True) is None
    tiny = lab.Lab("probe", argparse.Namespace(scale="tiny", seeds=1, workers=1, work=tmp_path, only=None))
    assert tiny._shipped("policy", 0, recipe, stage="finetune") is None


def test_steps_using_the_shipped_checkpoints_are_named_by_their_weights(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(lab, "shipped_digest", functools.cache(lab.shipped_digest.__wrapped__))  # a cache of its own
    x = lab.Lab("probe", argparse.Namespace(scale="tiny", seeds=1, workers=1, work=tmp_path / "w", only=None))
    argv = ["eval", "--policy", "default", "--goalgen", "default", "--instructions", "default"]

    def digest(root: Path, kind: str) -> str:
        return hashlib.sha256((root / "default" / kind / "model.safetensors").read_bytes()).hexdigest()[:10]

    shipped = grmg.pretrained.ROOT
    assert lab.shipped_by_content(argv) == [
        *["eval", "--policy", f"default@{digest(shipped, 'policy')}"],
        *["--goalgen", f"default@{digest(shipped, 'goalgen')}", "--instructions", "default"],
    ]
    named = x._named("evals", "tasks", argv)
    assert named.name != f"tasks-{x.key(argv)}"  # a step recorded without the digest is another step

    other = tmp_path / "pretrained"  # another shipped policy: one bit of its weights differs
    shutil.copytree(shipped / "default", other / "default")
    weights = other / "default" / "policy" / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 1
    weights.write_bytes(bytes(data))
    monkeypatch.setattr(grmg.pretrained, "ROOT", other)
    monkeypatch.setattr(lab, "shipped_digest", functools.cache(lab.shipped_digest.__wrapped__))
    assert x._named("evals", "tasks", argv) != named
    assert x._named("evals", "tasks", ["eval", "--goalgen", "default"]) == x._named(
        "evals", "tasks", ["eval", "--goalgen", f"default@{digest(shipped, 'goalgen')}"]
    )  # the goal generator is the same one


def test_scarcitys_text_only_row_is_the_tenth_policy_without_goal_image_and_no_goal_generator(
    tmp_path, monkeypatch
) -> None:
    x = lab.Lab("probe", argparse.Namespace(scale="shipped", seeds=2, workers=1, work=tmp_path, only=None))
    steps = []
    monkeypatch.setattr(x, "_step", lambda kind, label, out, argv, make=None: steps.append((kind, argv)) or {})
    agent, policy, goalgen = scarcity.models(x, scarcity.TEXT_ONLY, 1)
    assert agent == "grmg" and goalgen is None and Path(policy).name.startswith("policy-locator-s1-")
    trained = [argv for kind, argv in steps if kind == "train"]
    assert [a[a.index("--stage") + 1] for a in trained] == ["finetune", "locator"]  # the trunk, then its locator
    assert all("--no-goal-image" in a and a[a.index("--fraction") + 1] == "0.1" for a in trained)
    assert [kind for kind, _ in steps] == ["data", "train", "train"]  # no goal generator, no composed folder


MICRO = lab.Scale("tiny", 32, 2, 1, 1, 1, 1, 1, 1, 1)


def _micro(work: Path, **flags: bool) -> argparse.Namespace:
    """The options of a one-seed lab at the MICRO scale on the work folder `work`."""
    return argparse.Namespace(scale="micro", seeds=1, workers=1, work=work, only=None, **flags)


def test_invocations_sharing_a_work_folder_run_a_step_once(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    labs = [
        lab.Lab("probe", argparse.Namespace(scale="micro", seeds=1, workers=1, work=tmp_path, only=0)) for _ in "ab"
    ]
    with ThreadPoolExecutor(2) as pool:
        folders = list(pool.map(lambda x: x.data("full", 0), labs))
    assert folders[0] == folders[1]
    assert sorted(st["reused"] for x in labs for st in x.steps) == [False, True]  # one ran it, one waited
    assert len(list(folders[0].glob("*.mcap"))) == 2


def test_scarcitys_table_sizes_the_data_made_so_far_and_a_row_makes_only_its_own(
    reports, tmp_path, monkeypatch
) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    assert scarcity.data_sizes(lab.Lab("probe", _micro(tmp_path, table_only=True)), 0) == {}  # nothing yet, no error
    lab.Lab("probe", _micro(tmp_path)).data("full", 0)
    sizes = scarcity.data_sizes(lab.Lab("probe", _micro(tmp_path, table_only=True)), 0)
    assert list(sizes) == ["all demos (A-C)"] and sizes["all demos (A-C)"]["full"]["episodes"] == 2
    # a run of the text-only row alone: the script around its row (not run here) makes no play or hand data
    argv = ["scarcity.py", "--scale", "micro", "--work", str(tmp_path), "--only", "0", "--row", scarcity.TEXT_ONLY]
    monkeypatch.setattr(sys, "argv", argv)
    made = []
    monkeypatch.setattr(lab.Lab, "row", lambda self, label, *a: made.append(label) or (reports["random"], None, 0.1))
    scarcity.main()
    assert made == [scarcity.TEXT_ONLY] and not list(tmp_path.glob("data/play-*")) + list(tmp_path.glob("data/hand-*"))


def _table_from_rows(module, ran, tmp_path: Path, monkeypatch) -> tuple[str, str]:
    """`module`'s table written by --table-only on two MICRO seeds, each row's result on a seed
    given by `ran(label, seed)` (None: not run there yet): its Markdown before the rows not on every
    seed yet, and from them on."""
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    monkeypatch.setitem(tables.LIMITS, "micro", "A probe's scale.")
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")
    argv = [f"{module.__name__}.py", "--scale", "micro", "--seeds", "2", "--work", str(tmp_path / "w"), "--table-only"]
    monkeypatch.setattr(sys, "argv", argv)

    def row(self, label: str, seed: int, *_):
        if (done := ran(label, seed)) is None:
            self.missing.setdefault(label, []).append(seed)
        return done

    monkeypatch.setattr(lab.Lab, "row", row)
    module.main()
    table, later = (tmp_path / "results" / f"{module.__name__}.md").read_text().split(lab.LATER, 1)
    return table, later


def test_scarcitys_table_shows_a_row_one_seed_has_run_beside_the_complete_ones(reports, tmp_path, monkeypatch) -> None:
    def ran(label: str, seed: int):  # the random agent on every seed; the text-only row on seed 0
        if label == tables.FLOOR or (label == scarcity.TEXT_ONLY and seed == 0):
            return reports["random"], None, 0.25
        return None

    table, later = _table_from_rows(scarcity, ran, tmp_path, monkeypatch)
    assert f"| {tables.FLOOR} |" in table and scarcity.TEXT_ONLY not in table
    assert f"| {scarcity.TEXT_ONLY} (seed 0) |" in later


def test_table_two_compares_the_rows_every_seed_has_and_lists_the_others_apart(tmp_path, monkeypatch) -> None:
    def ran(label: str, seed: int):  # w/o progress has run on seed 0 only
        if label == "w/o progress" and seed == 1:
            return None
        psnr = 15.0 if label == goal_images.COPY else 20.0 + seed
        scores = {"generated": {"full": {"mse": 100.0, "psnr": psnr, "ssim": 0.5}}}
        return scores, scores

    table, later = _table_from_rows(goal_images, ran, tmp_path, monkeypatch)
    assert "| with progress | 100.0 ± 0.0 | 20.50 ± 0.71 |" in table and "| w/o progress" not in table
    assert "with progress beats copying the current frame on PSNR" in table  # the reading of the complete rows
    assert "| w/o progress (seed 0) | 100.0 | 20.00 |" in later
    saved = json.loads((tmp_path / "results" / "goal_images.json").read_text())
    assert list(saved["partial_results"]["D"]) == ["w/o progress (seed 0)"]


def test_the_no_action_table_reads_its_complete_rows_and_lists_the_hand_row_one_seed_has(
    reports, tmp_path, monkeypatch
) -> None:
    def ran(label: str, seed: int):  # the hand row has run on seed 0 only
        if label == no_action.WITH and seed == 1:
            return None
        scores = {"generated": {"full": {"mse": 100.0, "psnr": 15.0 if label == tables.COPY else 20.0, "ssim": 0.5}}}
        goal = None if label in no_action.BOUNDS else scores
        chain = None if label == tables.COPY else reports["random"]
        return {where: (goal, chain) for where in no_action.WHERE}

    table, later = _table_from_rows(no_action, ran, tmp_path, monkeypatch)
    assert f"| {no_action.WITHOUT} | 100.0 ± 0.0 | 20.00 ± 0.00 |" in table and f"| {no_action.WITH}" not in table
    assert f"{no_action.WITHOUT} beats copying the current frame on PSNR" in table
    assert f"Chains, D, unseen instructions: Measured: {no_action.WITHOUT} " in table  # one learnt row: no order
    assert f"| {no_action.WITH} (seed 0) | 100.0 | 20.00 |" in later and f"| {no_action.WITH} (seed 0) | 0%" in later


def test_an_interrupted_data_step_keeps_the_episodes_it_wrote(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    x = lab.Lab("probe", argparse.Namespace(scale="micro", seeds=1, workers=1, work=tmp_path, only=None))
    folder = x.data("full", 0)
    first = {p.name: p.stat().st_ino for p in folder.glob("*.mcap")}
    folder.with_name(folder.name + ".done.json").unlink()  # as if killed before its marker was written
    next(iter(folder.glob("*.mcap"))).unlink()  # ... with one episode still to write
    again = lab.Lab("probe", argparse.Namespace(scale="micro", seeds=1, workers=1, work=tmp_path, only=None))
    assert again.data("full", 0) == folder
    assert again.steps[0]["resumed"] and not again.steps[0]["reused"]
    assert lab.wall_cell(again.steps[0]).endswith(" (the resumed part only)")  # its earlier part is not timed
    now = {p.name: p.stat().st_ino for p in folder.glob("*.mcap")}
    kept = set(first) & set(now)
    assert len(now) == 2 and len(kept) == 1 and all(first[n] == now[n] for n in kept)


def test_training_steps_run_with_the_threads_asked_and_the_table_says_so(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")
    x = lab.Lab("probe", argparse.Namespace(scale="micro", seeds=1, workers=1, work=tmp_path / "w", threads=2))
    run = x.goalgen(x.data("full", 0), 0)
    assert [lab.threads(st) for st in x.steps] == [1, 2] and x.steps[1]["threads"] == 2  # data, then training
    script = tmp_path / "threads.py"
    script.write_text("import os, sys; open(sys.argv[1], 'w').write(os.environ['OMP_NUM_THREADS'])")
    x._command("probe", [str(script), str(tmp_path / "seen")], x.threads)
    assert (tmp_path / "seen").read_text() == "2"
    x.write("Probe", ["text"], {})
    md, data = (
        (tmp_path / "results" / "probe.md").read_text(),
        json.loads((tmp_path / "results" / "probe.json").read_text()),
    )
    assert data["settings"]["omp_num_threads"] == [1, 2] and "Some training steps ran with 2" in md
    assert md.count(" (2 threads) |") == 1 and run.name.startswith("goalgen")
    again = lab.Lab("probe", argparse.Namespace(scale="micro", seeds=1, workers=1, work=tmp_path / "w", threads=1))
    assert again.goalgen(again.data("full", 0), 0) == run and lab.threads(again.steps[1]) == 2  # reused as it ran


def test_a_run_of_one_seed_writes_no_table(reports, tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")
    x = lab.Lab("probe", argparse.Namespace(scale="tiny", seeds=2, workers=1, work=tmp_path / "w", only=1))
    assert x.seeds == [1]
    x.write("Probe", ["text"], {"results": reports})
    assert not (tmp_path / "results").exists()


def test_row_runs_only_the_rows_it_names_of_one_seed_in_the_tables_order(
    reports, tmp_path, monkeypatch, capsys
) -> None:
    def parse(*argv: str) -> argparse.Namespace:
        monkeypatch.setattr(sys, "argv", ["table.py", "--work", str(tmp_path), *argv])
        return lab.parse_args("probe")

    args = parse("--only", "1", "--seeds", "2", "--row", "c", "--row", "a")
    x = lab.Lab("probe", args)
    assert x.rows(["a", "b", "c"], 1) == ["a", "c"]
    assert x.missing == {"b": [1]} and x.complete({"a": [{}], "b": [], "c": [{}]}) == {"a": [{}], "c": [{}]}
    with pytest.raises(SystemExit, match="--row 'c' is not a row of this table"):
        x.rows(["a", "b"], 1)
    assert lab.Lab("probe", parse("--only", "0")).rows(["a", "b"], 0) == ["a", "b"]
    with pytest.raises(SystemExit):  # without --only a table would lose the rows left out
        parse("--row", "a")
    assert "--row needs --only" in capsys.readouterr().err
    # a row run alone is written up by nothing: no reading that needs the expert and random rows beside it
    x.write_chains("Probe", {"a": [reports["random"]]}, {"a": 1.0}, {})
    assert x.reading({"a": [reports["random"]]}, ["a"]) == ""


def test_table_only_runs_nothing_and_lists_the_rows_not_run_yet(reports, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")
    args = argparse.Namespace(scale="micro", seeds=1, workers=1, work=tmp_path / "w", only=None, table_only=True)
    x = lab.Lab("probe", args)
    with pytest.raises(lab.NotDone, match="step 'data full seed 0' is not in"):
        x.data("full", 0)
    assert not list((tmp_path / "w").glob("data/*/*.mcap"))  # nothing generated
    assert x.row("GR-MG", 0, x.data, "full", 0) is None and x.missing == {"GR-MG": [0]}
    assert "GR-MG, seed 0: not run yet; its next step is 'data full seed 0'" in capsys.readouterr().out
    assert x.row("random", 0, lambda: reports["random"]) is reports["random"]
    assert x.complete({"GR-MG": [], "random": [reports["random"]]}) == {"random": [reports["random"]]}
    x.write("Probe", ["text"], {"results": {}})
    assert (
        "Not run yet (their steps are not all in the work folder): GR-MG (seed 0)."
        in (tmp_path / "results" / "probe.md").read_text()
    )
    assert json.loads((tmp_path / "results" / "probe.json").read_text())["not_run_yet"] == {"GR-MG": [0]}


def test_unseen_phrasings_are_compared_with_the_training_ones_per_seed(reports) -> None:
    seen = {"GR-MG": [reports["hurried expert"], reports["hurried expert"]]}
    worse = {**reports["hurried expert"], "avg_len": reports["hurried expert"]["avg_len"] - 0.5}
    unseen = {"GR-MG": [reports["hurried expert"], worse]}
    m = reports["hurried expert"]["avg_len"]
    assert tables.unseen_cost(seen, unseen, ["GR-MG"]) == (
        f"GR-MG {m - 0.25:.2f} against {m:.2f} (-0.25; per seed +0.00, -0.50)."
    )


def test_a_table_goes_on_in_another_work_folder_from_the_steps_it_recorded(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")

    first = lab.Lab("probe", _micro(tmp_path / "a"))
    full, report = first.data("full", 0), first.chains("random", 0)
    first.write("Probe", ["text"], {"results": {"random": [report]}})
    in_a, in_b = (lab.Lab("probe", _micro(tmp_path / w)) for w in "ab")
    assert in_a.key([str(full), "--seed"]) == in_b.key(
        [str(tmp_path / "b" / full.relative_to(tmp_path / "a")), "--seed"]
    )  # names do not depend on where the work folder is

    table = lab.Lab("probe", _micro(tmp_path / "c", from_results=True, table_only=True))
    assert table.chains("random", 0) == report and table.steps[-1]["reused"]  # nothing runs under --table-only
    table.data("full", 0)
    table.write("Probe", ["text"], {"results": {"random": [report]}})  # what it reused, recorded again
    again = lab.Lab("probe", _micro(tmp_path / "b", from_results=True))
    assert again.chains("random", 0) == report and again.steps[-1]["reused"]  # the recorded evaluation
    moved = again.data("full", 0)
    assert moved.name == full.name and not moved.exists()  # recorded, and not made while nothing needs it
    assert (
        again.sizes(moved)
        == first.sizes(full)
        == {"full": {"episodes": 2, "frames": first.sizes(full)["full"]["frames"]}}
    )
    part = again.compose("part", [moved])  # a step not recorded yet needs it: it is made now, then used
    assert len(list(moved.glob("*.mcap"))) == 2 and len(list(part.glob("*.mcap"))) == 2
    assert [st["reused"] for st in again.steps] == [True, False, False]  # the data made again, then the links
    again.write("Probe", ["text"], {"results": {"random": [report]}})
    lab.Lab("probe", _micro(tmp_path / "d", from_results=True))
    links = json.loads(part.with_name(part.name + ".done.json").read_text())
    restored = json.loads((tmp_path / "d" / "data" / (part.name + ".done.json")).read_text())
    assert "command" not in restored and "command" not in links and restored["label"] == links["label"]


def test_an_evaluation_run_at_more_workers_is_the_same_step(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    report = lab.Lab("probe", _micro(tmp_path)).chains("random", 0)
    two = lab.Lab("probe", argparse.Namespace(scale="micro", seeds=1, workers=2, work=tmp_path, only=None))
    assert two.chains("random", 0) == report and two.steps[-1]["reused"]  # found, not run again


def test_a_step_records_the_checkout_s_files_by_their_path_in_it(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    x = lab.Lab("probe", _micro(tmp_path))
    x.chains("random", 0, instructions=lab.UNSEEN)
    done = json.loads(next((tmp_path / "evals").glob("*.done.json")).read_text())
    unseen = str(lab.UNSEEN.relative_to(lab.ROOT))
    assert unseen in done["hashed"] and unseen in done["command"] and str(lab.ROOT) not in json.dumps(done)
    assert lab.Lab("probe", _micro(tmp_path)).chains("random", 0, instructions=lab.UNSEEN) == done["report"]


def test_a_lab_names_the_recorded_steps_whose_output_it_would_make_again(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")

    first = lab.Lab("probe", _micro(tmp_path / "a", from_results=True))
    full = first.data("full", 0)
    first.chains("random", 0)
    first.write("Probe", ["text"], {"results": {}})
    assert first.absent() == ""  # everything it recorded is here
    wall = json.loads(next((tmp_path / "a").glob("data/*.done.json")).read_text())["wall_s"]
    x = lab.Lab("probe", _micro(tmp_path / "b", from_results=True))
    assert x.absent().startswith(f"1 recorded steps have no finished output in {tmp_path / 'b'}, {wall / 3600:.1f} h")
    assert x.absent().endswith(f"makes it again first: data full seed 0 ({wall / 60:.0f} min)")  # not the eval
    assert capsys.readouterr().out.splitlines()[-1] == f"[probe] {x.absent()}"
    moved = x.data("full", 0)  # recorded, not made: nothing needs it yet
    moved.mkdir()  # a remake begun and stopped: still to finish
    assert x.absent().endswith(f"data full seed 0 ({wall / 60:.0f} min, begun here)")
    assert x.sizes(moved) == first.sizes(full)  # the record's counts, not the remake's (none yet)
    marker = moved.with_name(moved.name + ".done.json")
    marker.write_text(json.dumps({**json.loads(marker.read_text()), "first_loss": 1.0, "final_loss": 0.5}))
    (moved / "log.jsonl").write_text('{"step": 1, "loss": 0.9}\n')  # as a training run's remake logs
    assert x.final_loss(moved) == {"first_loss": 1.0, "final_loss": 0.5}  # the record, not the remake's
    x.compose("part", [moved])  # a step needs the data: it is made again
    assert x.absent() == ""


def test_a_recorded_step_made_again_and_stopped_midway_is_finished_not_reused(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")

    first = lab.Lab("probe", _micro(tmp_path / "a", from_results=True))
    full = first.data("full", 0)
    first.write("Probe", ["text"], {"results": {}})
    episodes = sorted(full.glob("*.mcap"))

    def stopped_remake(work: str) -> tuple[lab.Lab, Path]:
        """A lab on a new folder whose remake of the recorded data was killed after one episode."""
        x = lab.Lab("probe", _micro(tmp_path / work, from_results=True))
        moved = x.data("full", 0)  # recorded, not made: nothing needs it yet
        moved.mkdir()
        shutil.copy(episodes[0], moved)
        return x, moved

    _, moved = stopped_remake("b")  # another invocation then asks for the data itself
    again = lab.Lab("probe", _micro(tmp_path / "b", from_results=True))
    assert again.data("full", 0) == moved and again.steps[-1]["resumed"] and not again.steps[-1]["reused"]
    assert len(list(moved.glob("*.mcap"))) == 2 and not lab._restored(moved.with_name(moved.name + ".done.json"))
    x, moved = stopped_remake("c")  # the invocation that found it recorded needs it for a later step
    part = x.compose("part", [moved])
    assert len(list(moved.glob("*.mcap"))) == 2 and len(list(part.glob("*.mcap"))) == 2


def test_the_act_row_is_planned_on_the_single_tasks_and_chains_of_every_other_agent_of_its_seed(
    tmp_path, monkeypatch
) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "studies"))
    import lerobot_act

    monkeypatch.setitem(lab.SCALES, "micro", dataclasses.replace(MICRO, resets=1, act_minutes=1))
    x = lab.Lab("probe", argparse.Namespace(scale="micro", seeds=2, workers=1, work=tmp_path, only=None))
    plan = lerobot_act.plan_given(json.dumps(x.act_plan(1)))
    tasks, chains = x.tasks("random", 1)["settings"], x.chains("random", 1)["settings"]  # real `grmg eval` reports
    assert (plan["seed"], plan["tasks"], plan["max_steps"]) == (tasks["seed"], tasks["tasks"], tasks["max_steps"])
    assert plan["chain_seed"] == chains["seed"] and plan["resets"] == 1 and plan["chains"] == 1
    assert plan["variants"] == ["D"] and plan["render_size"] == 32  # the size GR-MG's evaluations pass (--image-size)
    with pytest.raises(SystemExit, match="--plan lacks"):
        lerobot_act.plan_given(json.dumps({"variants": ["D"]}))


def test_relabelled_links_carry_the_new_phrasings_and_leave_the_source_as_it_was(tmp_path, monkeypatch) -> None:
    from grmg.episodes.folder import list_episodes

    monkeypatch.setitem(lab.SCALES, "micro", MICRO)
    x = lab.Lab("probe", argparse.Namespace(scale="micro", seeds=1, workers=1, work=tmp_path, only=None))
    test = x.data("test", 0)
    before = {e.id: e.meta.instruction for e in list_episodes(test)}
    unseen = {e.meta.task: f"please do the {e.meta.task.replace('_', ' ')} thing" for e in list_episodes(test)}
    moved = x.relabelled(test, unseen)
    assert {e.id: e.meta.instruction for e in list_episodes(moved)} == {
        e.id: unseen[e.meta.task] for e in list_episodes(test)
    }
    assert {e.id: e.meta.instruction for e in list_episodes(test)} == before != {}
    again = lab.Lab("probe", argparse.Namespace(scale="micro", seeds=1, workers=1, work=tmp_path, only=None))
    assert again.relabelled(test, unseen) == moved and again.steps[-1]["reused"]  # a step like the others


def test_rows_some_seeds_have_not_run_yet_get_a_table_of_their_own(reports, tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(lab, "RESULTS", tmp_path / "results")
    args = argparse.Namespace(scale="tiny", seeds=2, workers=1, work=tmp_path / "w", only=None, table_only=True)
    x = lab.Lab("probe", args)

    def not_yet() -> None:
        raise lab.NotDone("not yet", "policy seed 1")

    rows = {"GR-MG": [], "random": []}
    for seed in x.seeds:
        rows["random"].append(x.row("random", seed, lambda: reports["random"]))
        if done := x.row("GR-MG", seed, (lambda: reports["hurried expert"]) if seed == 0 else not_yet):
            rows["GR-MG"].append(done)
    assert x.complete(rows) == {"random": rows["random"]}
    assert x.partial(rows) == {"GR-MG (seed 0)": [reports["hurried expert"]]}
    x.write_chains("Probe", x.complete(rows), {}, {}, partial=(x.partial(rows), None))
    md = (tmp_path / "results" / "probe.md").read_text()
    table, later = md.split("rows not on every seed yet")
    assert "GR-MG" not in table and "| GR-MG (seed 0) |" in later
    assert json.loads((tmp_path / "results" / "probe.json").read_text())["partial_results"]["GR-MG (seed 0)"]


def test_an_interrupted_lab_tells_its_training_step_to_stop_and_the_step_checkpoints(tmp_path, capsys) -> None:
    """Ctrl+C (here a SIGINT to the lab alone) mid-step: the lab sends the step SIGTERM and waits, so
    a training run checkpoints the step it reached instead of dying with the last periodic one."""
    x = lab.Lab("probe", argparse.Namespace(scale="tiny", seeds=1, workers=1, work=tmp_path / "work"))
    run = tmp_path / "run"
    script = tmp_path / "train_toy.py"  # a script step, as `_program` runs one
    script.write_text('import runpy\nrunpy.run_module("grmg.train.launch", run_name="__main__")\n')
    argv = [str(script), *ENDLESS_TOY, "--out", str(run)]

    def interrupt_once_it_trains() -> None:
        wait_until_logged(run)
        os.kill(os.getpid(), signal.SIGINT)

    with ThreadPoolExecutor(1) as pool:
        pool.submit(interrupt_once_it_trains)
        with pytest.raises(KeyboardInterrupt):
            x._command("toy training", argv)
    out = capsys.readouterr().out
    step = int(latest_checkpoint(run, training=True).name.removeprefix("step_"))
    assert "[probe] toy training: stopping ..." in out
    assert f"stopped by SIGTERM at step {step} of {ENDLESS_STEPS}; checkpoint {step_dir(run, step)}" in out


def test_the_floor_caveat_is_written_only_when_every_learnt_agent_is_at_the_floor(reports) -> None:
    """A learnt row far above the random agent is not 'at the random floor'; one level with it is."""
    rows = {tables.CEILING: [reports["hurried expert"]], tables.FLOOR: [reports["random"]]}
    caveat = "Chain success at the random floor says how small the run is"
    above = tables.chain_reading({**rows, "learnt": [reports["hurried expert"]]}, ["learnt"], 4, 1, "tiny")
    level = tables.chain_reading({**rows, "learnt": [reports["random"]]}, ["learnt"], 4, 1, "tiny")
    assert reports["hurried expert"]["avg_len"] > reports["random"]["avg_len"] + 2 * tables.chain_se(reports["random"])
    assert caveat not in above and "What limits it:" in above
    assert caveat in level
