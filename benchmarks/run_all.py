"""Every speed and size figure in one table: runs each script of benchmarks/speed/, reads the figures
back from its JSON and writes benchmarks/results/performance.md.

    python benchmarks/run_all.py [--only NAME ...] [--full] [--note TEXT] [--list]

Each script runs as its own subprocess from this checkout (PYTHONPATH set to it, so the figures are
this code's, not an installed copy's) with OMP_NUM_THREADS=1 (two threads on two shared cores were
several times slower) and MUJOCO_GL=egl. By default scripts that have one get ``--quick``: the same
measurement over fewer repetitions, so the whole run takes about a quarter of an hour on two cores;
``--full`` uses every script's own defaults. Each script's JSON, Markdown and log go to
``--results`` (default benchmarks/results/run_all/), so a quick run never overwrites the full
per-script results next to it. A script that fails or writes no usable JSON is named on stderr and
in the report, the others are still reported, and the exit status is 1.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import figures
from figures import Figure, number
from report import shown

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


@dataclass(frozen=True)
class Bench:
    name: str  # the script is benchmarks/speed/<name>.py and its collector figures.<name>
    quick: bool  # the script has a --quick option

    @property
    def script(self) -> str:
        """The script's path under benchmarks/."""
        return f"speed/{self.name}.py"

    @property
    def collect(self) -> Callable[[dict], list[Figure]]:
        return getattr(figures, self.name)


BENCHES = (
    Bench("sim_speed", quick=False),
    Bench("data_generate", quick=True),
    Bench("dataset_speed", quick=True),
    Bench("folder_speed", quick=False),
    Bench("teleop_loop", quick=True),
    Bench("workbench_load", quick=True),
    Bench("text_encoder", quick=True),
    Bench("goalgen_speed", quick=True),
    Bench("policy_speed", quick=True),
    Bench("agent_speed", quick=True),
)

# Figures wanted that no script here measures, and why: (figure, reason, only when --quick). Kept by
# hand: a figure that nothing measures must be named, never filled in.
NOT_MEASURED = (
    ("goal generator and policy `gpu` configurations on a GPU", "every script here runs on the CPU", False),
    (
        "goal generator `gpu` configuration on this CPU",
        "`--quick` leaves it out (its warm-up, one training step and "
        "a few 128 px goals ran past 5 min and 6.5 GB on the loaded 2 cores); `--full` measures it",
        True,
    ),
    ("`grmg train policy --stage video` samples/s", "policy_speed.py times the pretrain stage's step only", False),
)

# Not speed or size: quality figures with their own results files, listed so that nobody looks here.
QUALITY = ("expert_success.md", "expert_success_hand.md", "agent_tasks.md", "goalgen_cpu_quality.md")


@dataclass
class Outcome:
    bench: Bench
    seconds: float
    options: list[str]  # what the script was given after its path
    figures: list[Figure] = field(default_factory=list)
    error: str | None = None  # why the script gave no figures, naming it


def child_env() -> dict[str, str]:
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return os.environ | {"OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONPATH": path}


def _tail(log: Path, lines: int = 3) -> str:
    text = log.read_text(errors="replace").replace("\r", "\n").strip().splitlines()
    return " | ".join(line.strip() for line in text[-lines:] if line.strip()) or "(no output)"


def _argument(path: Path) -> str:
    """A path to give a script, which runs in the checkout's root: relative to it when inside it."""
    full = path.resolve()
    return str(full.relative_to(ROOT)) if full.is_relative_to(ROOT) else str(full)


def run_bench(bench: Bench, results: Path, quick: bool, timeout_s: float, extra: tuple[str, ...] = ()) -> Outcome:
    """Run one script into ``results`` and read its figures; failures come back as ``error``.
    ``extra`` options go to the script after run_all's own (the tests use it to make one fail)."""
    out = results / bench.name
    log = results / "logs" / f"{bench.name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").unlink(missing_ok=True)  # a stale result must not pass for this run's
    options = ["--out", _argument(out), *(["--quick"] if quick and bench.quick else []), *extra]
    start = time.perf_counter()
    try:
        with log.open("w") as f:
            command = [sys.executable, str(HERE / bench.script), *options]
            proc = subprocess.run(
                command, stdout=f, stderr=subprocess.STDOUT, env=child_env(), cwd=ROOT, timeout=timeout_s
            )
    except subprocess.TimeoutExpired:
        error = f"{bench.script} ran past {timeout_s:.0f} s ({shown(log)})"
        return Outcome(bench, time.perf_counter() - start, options, error=error)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        error = f"{bench.script} exited with status {proc.returncode}: {_tail(log)} ({shown(log)})"
        return Outcome(bench, seconds, options, error=error)
    try:
        return Outcome(bench, seconds, options, bench.collect(json.loads(out.with_suffix(".json").read_text())))
    except (OSError, ValueError, KeyError, TypeError) as e:
        error = f"{bench.script} wrote no usable {shown(out.with_suffix('.json'))}: {e!r}"
        return Outcome(bench, seconds, options, error=error)


def machine(load_at_start: tuple[float, float, float]) -> dict[str, object]:
    """What the figures depend on: cores, CPU, the torch threads a child gets, and the load."""
    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        names = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
                 if line.startswith("model name")]  # fmt: skip
        model = names[0] if names else model
    probe = [sys.executable, "-c", "import torch; print(torch.get_num_threads())"]
    threads = subprocess.run(probe, capture_output=True, text=True, env=child_env()).stdout.strip() or "?"
    return {"cores": os.cpu_count(), "cpu": model, "torch_threads": threads, "load_at_start": load_at_start}


def _commit() -> str:
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                           text=True, cwd=ROOT).stdout.strip()  # fmt: skip
    return (head.stdout.strip() or "unknown") + (" with uncommitted changes" if dirty else "")


def table(outcomes: list[Outcome]) -> str:
    lines = ["| figure | value | unit | script | baseline (same run) | speed-up |", "|---" * 6 + "|"]
    for o in outcomes:
        for f in o.figures:
            speedup = "" if f.speedup is None else f"{f.speedup:.2f}x"
            lines.append(f"| {f.name} | {number(f.value)} | {f.unit} | {o.bench.script} | {f.baseline} | {speedup} |")
        if o.error:
            lines.append(f"| **not measured: {o.bench.script} failed** | | | {o.bench.script} | | |")
    return "\n".join(lines)


def report(
    outcomes: list[Outcome], info: dict[str, object], quick: bool, note: str, wall_s: float, results: Path
) -> str:
    load = "/".join(f"{x:.2f}" for x in info["load_at_start"])
    load_end = "/".join(f"{x:.2f}" for x in os.getloadavg())
    mode = "`--quick` where a script has it (same measurement, fewer repetitions)" if quick else "full defaults"
    lines = [
        "# Performance figures",
        "",
        f"Measured {datetime.now().astimezone():%Y-%m-%d %H:%M %Z} by `python benchmarks/run_all.py` at commit "
        f"{_commit()}, scripts run with {mode}, in {wall_s / 60:.1f} min.",
        "",
        f"Machine: {info['cores']} cores, {info['cpu']}, torch threads {info['torch_threads']} "
        f"(OMP_NUM_THREADS=1), load average {load} at the start and {load_end} at the end (1/5/15 min).",
    ]
    if note:
        lines += ["", f"Note: {note}"]
    lines += [
        "",
        f"Each script's own table, raw JSON and log: `{shown(results)}/`. Speed-up: how many times faster than the "
        "baseline measured in the same run (below 1: slower).",
        "",
        table(outcomes),
    ]
    failed = [o for o in outcomes if o.error]
    if failed:
        lines += ["", "## Failed", ""] + [f"- {o.error}" for o in failed]
    lines += ["", "## Asked for, not measured", ""]
    lines += [f"- {what}: {why}." for what, why, only_quick in NOT_MEASURED if quick or not only_quick]
    lines += ["", "## Runs", "", "| script | seconds | options |", "|---|---|---|"]
    lines += [f"| {o.bench.script} | {o.seconds:.0f} | `{' '.join(map(shown, o.options))}` |" for o in outcomes]
    lines += ["", "Quality figures (not speed or size) are in " + ", ".join(f"`results/{q}`" for q in QUALITY) + "."]
    return "\n".join(lines) + "\n"


def select(only: list[str] | None) -> list[Bench]:
    if not only:
        return list(BENCHES)
    known = {b.name: b for b in BENCHES}
    unknown = [n for n in only if n.removesuffix(".py") not in known]
    if unknown:
        raise SystemExit(f"run_all: unknown benchmark {', '.join(unknown)}; choose from {', '.join(known)}")
    return [known[n.removesuffix(".py")] for n in only]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these scripts (see --list)")
    parser.add_argument("--list", action="store_true", help="list the scripts and which have --quick")
    parser.add_argument("--full", action="store_true", help="run every script at its own defaults (no --quick)")
    parser.add_argument("--note", default="", help="a line for the report's header (e.g. what else loads the machine)")
    parser.add_argument("--results", type=Path, default=HERE / "results" / "run_all", help="per-script outputs")
    parser.add_argument(
        "--report",
        type=Path,
        help="the table's file (default results/performance.md; with --only "
        "RESULTS/subset.md, so that a partial run never replaces the full table)",
    )
    parser.add_argument("--timeout", type=float, default=1800, help="seconds one script may run (default 1800)")
    args = parser.parse_args(argv)
    if args.list:
        for b in BENCHES:
            print(f"{b.name:14s} {'--quick' if b.quick else 'no --quick'}  benchmarks/{b.script}")
        return 0
    benches = select(args.only)
    load = os.getloadavg()
    info = machine(load)
    start, outcomes = time.perf_counter(), []
    for i, bench in enumerate(benches, 1):
        print(f"[{i}/{len(benches)}] {bench.script} ...", flush=True)
        outcome = run_bench(bench, args.results, not args.full, args.timeout)
        outcomes.append(outcome)
        if outcome.error:
            print(f"run_all: FAILED {outcome.error}", file=sys.stderr, flush=True)
        else:
            print(f"    {len(outcome.figures)} figures in {outcome.seconds:.0f} s", flush=True)
    md = report(outcomes, info, not args.full, args.note, time.perf_counter() - start, args.results)
    path = args.report or (args.results / "subset.md" if args.only else HERE / "results" / "performance.md")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(md)
    print(md)
    print(f"wrote {path}")
    return 1 if any(o.error for o in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main())
