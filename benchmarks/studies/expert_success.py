"""Scripted-expert success per task and scene variant, from random resets.

    python benchmarks/studies/expert_success.py --seeds 25 [--variants A,B,C,D] [--tasks ...] [--embodiment hand]

Prints a table (and writes it as Markdown and JSON under benchmarks/results/) of successes over
attempts. Seeds whose setup tasks fail are counted separately: they say nothing about the task.
``--embodiment hand`` runs the same expert with the floating hand (no arm); its results go to
``expert_success_hand.{md,json}`` unless ``--out`` says otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

from report import RESULTS
from tqdm import tqdm

from grmg.sim.demos import SetupFailed, demonstrate
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.tasks import TASKS
from grmg.sim.variants import VARIANTS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=25, help="demonstrations per task and variant")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--embodiment", default="arm", choices=["arm", "hand"], help="robot body (default arm)")
    parser.add_argument("--out", type=Path, help="results path without suffix (default results/expert_success[_hand])")
    args = parser.parse_args()
    out = args.out or RESULTS / ("expert_success" if args.embodiment == "arm" else f"expert_success_{args.embodiment}")
    variants, tasks = args.variants.split(","), args.tasks.split(",")
    table: dict[str, dict[str, dict[str, int]]] = {}
    started = time.perf_counter()
    steps = 0
    for v in variants:
        env = TabletopEnv(EnvConfig(variant=v, render=False, embodiment=args.embodiment))
        for name in tqdm(tasks, desc=f"variant {v}"):
            cell = {"successes": 0, "attempts": 0, "setup_failed": 0}
            for seed in range(args.seeds):
                try:
                    r = demonstrate(env, TASKS[name], seed)
                except SetupFailed:
                    cell["setup_failed"] += 1
                    continue
                cell["attempts"] += 1
                cell["successes"] += int(r.success)
                steps += r.steps
            table.setdefault(name, {})[v] = cell
    wall = time.perf_counter() - started
    header = "| task | " + " | ".join(variants) + " |\n|---|" + "---|" * len(variants)
    rows = []
    for name in tasks:
        cells = []
        for v in variants:
            c = table[name][v]
            rate = c["successes"] / max(1, c["attempts"])
            cells.append(f"{c['successes']}/{c['attempts']} ({100 * rate:.0f}%)")
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    worst = min(c["successes"] / max(1, c["attempts"]) for t in table.values() for c in t.values())
    md = (
        f"# Scripted expert success ({args.embodiment})\n\n{args.seeds} random resets per task and variant, "
        f"{steps} measured control steps, {wall:.0f} s wall.\n\n{header}\n"
        + "\n".join(rows)
        + f"\n\nworst cell: {100 * worst:.1f}%\n"
    )
    print(md)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(md)
    out.with_suffix(".json").write_text(
        json.dumps({"embodiment": args.embodiment, "seeds": args.seeds, "wall_s": wall, "table": table}, indent=1)
    )


if __name__ == "__main__":
    main()
