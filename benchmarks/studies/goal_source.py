"""What do generated goal images cost the policy? The same policy on the same initial states, given
the oracle goal image (the final frame of the scripted expert's demonstration from that state) or
driven by the GR-MG agent, which generates its goals with the goal generator as it goes.

    MUJOCO_GL=egl python benchmarks/studies/goal_source.py --policy CKPT --goalgen CKPT [--variant A]
        [--tasks open_drawer,...] [--seeds 5] [--max-steps 80] [--out benchmarks/results/goal_source]

Resets and restored states come from benchmarks/studies/policy_learning.py's `evaluate_agents`; seeds start
at 10000 (never used for training data). One torch thread.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import torch
from policy_learning import DEFAULT_TASKS, PolicyAgent, evaluate_agents
from report import RESULTS, add_out_option, markdown_table, save, settings

from grmg.agents.factory import GRMGAgentFactory


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True, help="policy checkpoint or run folder (or 'default')")
    ap.add_argument("--goalgen", required=True, help="goal generator checkpoint or run folder (or 'default')")
    ap.add_argument("--variant", default="A", help="scene variant (default A)")
    ap.add_argument("--tasks", default=DEFAULT_TASKS, help="comma-separated tasks (default: the six articulated ones)")
    ap.add_argument("--seeds", type=int, default=5, help="initial states per task (default 5)")
    ap.add_argument("--max-steps", type=int, default=80, help="steps allowed per task (default 80)")
    ap.add_argument("--text-guidance", type=float, help="override the goal generator's text guidance")
    ap.add_argument("--image-guidance", type=float, help="override the goal generator's image guidance")
    add_out_option(ap, RESULTS / "goal_source")
    args = ap.parse_args()
    torch.set_num_threads(1)
    guidance = {"text_guidance": args.text_guidance, "image_guidance": args.image_guidance}
    sampling = {k: v for k, v in guidance.items() if v is not None}
    factory = GRMGAgentFactory(args.policy, args.goalgen, torch_threads=1, sampling=sampling)
    policy, _ = factory.models()
    agents = {
        "oracle goal": lambda goal, _seed: PolicyAgent(policy, goal),
        "generated goals (GR-MG agent)": lambda _goal, seed: factory(seed),
    }
    tasks = args.tasks.split(",")
    start = time.perf_counter()
    results = evaluate_agents(agents, tasks, range(10_000, 10_000 + args.seeds), args.variant, args.max_steps)
    wall = time.perf_counter() - start
    # A row per task (tables stay readable for all 20), a column per agent, the mean over tasks last.
    rates = {a: [sum(v) / len(v) if v else float("nan") for v in per_task.values()] for a, per_task in results.items()}
    rows = [[task, *(f"{100 * rates[a][i]:.0f}%" for a in results)] for i, task in enumerate(tasks)]
    rows.append(["**mean**", *(f"**{100 * sum(r) / len(r):.0f}%**" for r in rates.values())])
    _, goalgen = factory.models()
    title = f"Oracle vs generated goal images, variant {args.variant}"
    title += f" (guidance text {goalgen.config.text_guidance}, image {goalgen.config.image_guidance})"
    md = markdown_table(title, ["task", *results], rows)
    md += f"\n{args.seeds} initial states per task, at most {args.max_steps} steps, {wall / 60:.1f} min.\n"
    save(args.out, md, {"settings": settings(args), "results": results, "wall_s": wall})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
