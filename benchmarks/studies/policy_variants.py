"""Which policy settings help? The same single tasks from the same resets for each variant of the agent.

    MUJOCO_GL=egl python benchmarks/studies/policy_variants.py --runs RUNS \\
        --variant "shipped=default" --variant "shipped, ensembled=default --ensemble" \\
        --variant "wrist 96 px=w96" [--resets 5] [--seed 5000] [--tasks a,b,...] [--work W] [--out STEM]

Each ``--variant`` is ``NAME=POLICY [grmg eval arguments]``: POLICY is ``default`` (the shipped
checkpoint) or a run folder under ``--runs``, the arguments go to `grmg eval` (``--ensemble``,
``--regenerate-every 3``, ``--sample-steps 4``, ...; ``--goalgen NAME`` names a goal generator run
under ``--runs`` the same way). Every variant runs `grmg eval --mode tasks` on variant A, with the
shipped goal generator unless it names another, one process each, from the same resets: seeds from
5000, apart from the seeds 0.. that the shipped agent's study (agent_tasks.py) reports on, so choosing
settings here never looks at the resets the reported numbers come from. The default tasks are the ones the shipped agent
is weakest at (lifting, placing, stacking, two pushes, the left door). Reports are kept in the work
folder and reused by reruns. Writes benchmarks/results/policy_variants.{md,json}.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling agent study's runner
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

from agent_tasks import run
from report import RESULTS, add_out_option, save

TASKS = (
    "lift_red_block,lift_green_block,lift_blue_block,place_red_block_in_drawer,place_blue_block_in_drawer,"
    "stack_blocks,push_green_block_right,push_red_block_left,slide_door_left"
)


def variant_command(spec: str, args: argparse.Namespace) -> tuple[str, list[str]]:
    name, sep, rest = spec.partition("=")
    words = shlex.split(rest)
    if not sep or not name.strip() or not words:
        raise SystemExit(f"--variant {spec!r}: expected NAME=POLICY [grmg eval arguments]")
    policy, extra = in_runs(words[0], args.runs), words[1:]
    goalgen = "default"
    if "--goalgen" in extra:  # a goal generator run by name, like the policy
        at = extra.index("--goalgen")
        if at + 1 == len(extra):
            raise SystemExit(f"--variant {spec!r}: --goalgen needs a run name or default")
        goalgen, extra = in_runs(extra[at + 1], args.runs), extra[:at] + extra[at + 2 :]
    cmd = ["eval", "--variant", "A", "--mode", "tasks", "--workers", "1", "--quiet", "--resets", str(args.resets),
           "--seed", str(args.seed), "--tasks", args.tasks, "--agent", "grmg", "--policy", policy,
           "--goalgen", goalgen, *extra]  # fmt: skip
    return name.strip(), cmd


def in_runs(name: str, runs: Path) -> str:
    """``default`` (the shipped checkpoint) as it is, any other name as a run folder under ``runs``."""
    return name if name == "default" else str(runs / name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", action="append", required=True, help="NAME=POLICY [grmg eval arguments] (repeat)")
    ap.add_argument("--runs", type=Path, default=Path("runs"), help="folder of the variants' run folders")
    ap.add_argument("--resets", type=int, default=5, help="resets per task (default 5)")
    ap.add_argument("--seed", type=int, default=5000, help="first reset seed (default 5000)")
    ap.add_argument("--tasks", default=TASKS, help="comma-separated tasks (default: the shipped agent's weakest)")
    ap.add_argument("--work", type=Path, default=Path("runs") / "policy_variants", help="reports, reused by reruns")
    add_out_option(ap, RESULTS / "policy_variants")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    reports = {}
    for spec in args.variant:
        name, cmd = variant_command(spec, args)
        slug = "".join(c if c.isalnum() else "_" for c in name)
        report = run(cmd, args.work / f"{slug}.json")
        report["command"] = report["command"].replace(f"{args.runs.absolute()}/", "").replace(f"{args.runs}/", "")
        reports[name] = report
    names = list(reports)
    tasks = list(reports[names[0]]["per_task"])
    lines = [
        f"# Agent variants on the shipped agent's weakest tasks (A, {args.resets} resets from seed {args.seed})",
        "",
        "| task | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for task in tasks:
        cells = [
            f"{int(r['per_task'][task]['successes'])}/{int(r['per_task'][task]['attempts'])}" for r in reports.values()
        ]
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    lines.append("| mean | " + " | ".join(f"{100 * r['mean_task_success']:.0f}%" for r in reports.values()) + " |")
    lines += ["", "## Commands (policies and goal generators other than default are run folders by name)", ""]
    lines += [f"- {name}: `{r['command']}` ({r['command_wall_s'] / 60:.1f} min)" for name, r in reports.items()]
    data = {name: {k: r[k] for k in ("per_task", "mean_task_success", "command")} for name, r in reports.items()}
    save(args.out, "\n".join(lines) + "\n", {"resets": args.resets, "seed": args.seed, "variants": data})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
