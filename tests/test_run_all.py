"""benchmarks/run_all.py on a real quick run of a cheap benchmark (text_encoder: MiniLM on a few
hundred prompts): the table holds exactly the figures in the JSON the script wrote, a failing script
is named and the rest still reported, and a stale result never passes for a new one."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import figures  # noqa: E402
import run_all  # noqa: E402


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> tuple[Path, int]:
    results = tmp_path_factory.mktemp("results")
    status = run_all.main(["--only", "text_encoder", "--results", str(results), "--note", "a test run"])
    return results, status


def rows(md: str) -> dict[str, list[str]]:
    """The report's table as {figure: [value, unit, script, baseline, speed-up]}."""
    block = md.split("| figure |", 1)[1].split("\n\n", 1)[0].splitlines()[2:]  # the rows under the header
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in block]
    return {c[0]: c[1:] for c in cells}


def test_the_table_holds_the_figures_of_the_json_the_script_wrote(quick_run):
    results, status = quick_run
    assert status == 0
    assert not (BENCHMARKS / "results" / "subset.md").exists()
    md = (results / "subset.md").read_text()  # --only never replaces results/performance.md
    data = json.loads((results / "text_encoder.json").read_text())
    assert data["settings"]["quick"] and data["settings"]["repeats"] == 2  # run_all asked for --quick
    table = rows(md)
    expected = figures.text_encoder(data)
    assert len(table) == len(expected) == 4
    for f in expected:
        value, unit, script, _, speedup = table[f.name]
        assert (value, unit, script) == (figures.number(f.value), f.unit, "speed/text_encoder.py")
        assert (speedup != "") == (f.speedup is not None)
    batch32 = next(r for r in data["rows"] if r["batch"] == 32)
    cached = table["MiniLM, batch 32, 1 thread(s), from the prompt cache"]
    assert cached[0] == figures.number(batch32["cached_ms"])
    assert cached[4] == f"{batch32['uncached_ms'] / batch32['cached_ms']:.2f}x"  # ms: faster when smaller
    assert table["MiniLM first call (import, load, encode one)"][0] == figures.number(data["first_call_ms"])


def test_the_header_names_the_machine_and_the_gaps(quick_run):
    md = (quick_run[0] / "subset.md").read_text()
    assert "torch threads 1 (OMP_NUM_THREADS=1)" in md
    assert re.search(r"load average (\d+\.\d\d/){2}\d+\.\d\d at the start and (\d+\.\d\d/){2}\d+\.\d\d at the end", md)
    assert "Note: a test run" in md
    assert f"raw JSON and log: `{run_all.shown(quick_run[0])}/`" in md
    assert str(quick_run[0]) not in md  # the results folder is outside the checkout: no machine path
    assert f"Machine: {__import__('os').cpu_count()} cores" in md
    for what, why, _ in run_all.NOT_MEASURED:
        assert f"- {what}: {why}." in md
    assert "| speed/text_encoder.py |" in md.split("## Runs")[1]
    assert "## Failed" not in md


def test_a_failing_script_is_named_and_the_others_still_reported(quick_run, tmp_path):
    results, _ = quick_run
    bench = next(b for b in run_all.BENCHES if b.name == "text_encoder")
    stale = tmp_path / "text_encoder.json"
    stale.write_text((results / "text_encoder.json").read_text())  # a result from an earlier run
    failed = run_all.run_bench(bench, tmp_path, quick=True, timeout_s=120, extra=("--threads", "zero"))
    assert failed.figures == [] and not stale.exists()
    assert failed.error.startswith("speed/text_encoder.py exited with status 2") and "invalid int value" in failed.error
    good = run_all.Outcome(
        bench, 1.0, [], figures.text_encoder(json.loads((results / "text_encoder.json").read_text()))
    )
    md = run_all.report([good, failed], run_all.machine((0.0, 0.0, 0.0)), True, "", 1.0, tmp_path)
    table = rows(md)
    assert "**not measured: speed/text_encoder.py failed**" in table
    assert sum(1 for cells in table.values() if cells[2] == "speed/text_encoder.py") == 4 + 1
    assert f"## Failed\n\n- {failed.error}" in md


def test_list_and_unknown_names(capsys):
    assert run_all.main(["--list"]) == 0
    listed = capsys.readouterr().out
    for bench in run_all.BENCHES:
        assert bench.name in listed and (BENCHMARKS / bench.script).exists() and callable(bench.collect)
    with pytest.raises(SystemExit, match="unknown benchmark nosuch; choose from sim_speed"):
        run_all.main(["--only", "nosuch"])
