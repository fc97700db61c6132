"""Does the policy go where the block is? Where it first closes the gripper, against the block.

    MUJOCO_GL=egl python benchmarks/studies/grasp_tracking.py --runs RUNS \\
        --policy "shipped=default" --policy "keypoints=kp16" [--task lift_red_block] [--resets 16] \\
        [--goal-source oracle] [--goalgen default] [--out STEM]

Success rates say *that* block tasks fail; this says *how*. For each policy, ``--resets`` feasible
resets of ``--task`` on variant A (seeds from 100, apart from the reported studies' 0..9 and the
variants study's 5000..), with oracle goals by default (the frame the scripted expert reaches, so a
poor generated goal cannot be the reason; ``--goal-source generated`` gives the agent's own), up to
40 steps. At the first step the gripper command turns
from open to closed, the end effector's table position is compared with the block's position at
the start, per table axis: the slope of the closing position on the block position over the resets
(1: the policy follows the block; 0: it goes to the same place whatever the scene) and the mean
absolute error. The scripted expert is the reference row. For a policy with a keypose head
(``w_keypose``) the same is reported for its estimate of the grasp point at the first step and at
the step before it closes: whether it knew where the block was, and whether it still did when it
closed. Writes benchmarks/results/grasp_tracking.{md,json}.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
from report import RESULTS, add_out_option, add_policy_options, named_policies, save, shown

from grmg.agents.factory import GRMGAgentFactory
from grmg.agents.grmg_agent import GOAL_SOURCES, GRMGSettings
from grmg.evaluation.tasks import prepare_feasible
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.expert import ExpertAgent
from grmg.sim.runner import Agent, run_subtask
from grmg.sim.tasks import get_task

AXES = ("x", "y")
MAX_STEPS = 40


def closing_positions(env: TabletopEnv, make_agent, task_name: str, seeds: list[int]) -> dict[str, np.ndarray]:
    """(N, 2) table positions: "block" at the start, "closed" the end effector at the first close,
    and for an agent with a keypose estimate, "estimate_start" and "estimate_close" (its estimate at
    the first step and at the step that commanded the close); (N,) "success" of the subtask."""
    task = get_task(task_name)
    colour = task.color
    if colour is None:
        raise SystemExit(f"--task {task_name}: not a block task")
    names = ("block", "closed", "estimate_start", "estimate_close", "success")
    rows: dict[str, list[np.ndarray]] = {k: [] for k in names}
    for base in seeds:
        agent: Agent = make_agent(prepare_feasible(env, task, base))
        log: list[tuple[np.ndarray, np.ndarray, float, np.ndarray | None]] = []

        def on_step(obs, action, log=log, agent=agent) -> None:
            estimate = getattr(getattr(agent, "state", None), "keypose", None)
            block = env.world_state().blocks[colour].pos[:2].copy()
            log.append((obs.ee_pos[:2].copy(), block, float(action[6]), None if estimate is None else estimate[:2]))

        rows["success"].append(np.array(run_subtask(env, agent, task, on_step=on_step, max_steps=MAX_STEPS).success))
        grip = np.array([entry[2] for entry in log])
        closing = np.flatnonzero((grip[1:] < 0.5) & (grip[:-1] >= 0.5))
        at = closing[0] + 1 if len(closing) else len(log) - 1  # never closed: where it ended up
        rows["block"].append(log[0][1])
        rows["closed"].append(log[at][0])
        if log[0][3] is not None:
            rows["estimate_start"].append(log[0][3])
            rows["estimate_close"].append(log[at - 1][3] if at else log[0][3])
    return {k: np.array(v) for k, v in rows.items() if v}


def tracking(closes: np.ndarray, blocks: np.ndarray) -> dict[str, float]:
    row = {}
    for i, axis in enumerate(AXES):
        slope, _ = np.polyfit(blocks[:, i], closes[:, i], 1)
        row[f"slope_{axis}"] = round(float(slope), 2)
        row[f"error_{axis}_cm"] = round(float(np.abs(closes[:, i] - blocks[:, i]).mean() * 100), 2)
        row[f"block_spread_{axis}_cm"] = round(float(blocks[:, i].std() * 100), 2)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_policy_options(ap)
    ap.add_argument("--task", default="lift_red_block", help="a block task (default lift_red_block)")
    ap.add_argument("--resets", type=int, default=16)
    ap.add_argument(
        "--goal-source", default="oracle", choices=GOAL_SOURCES, help="the agent's goal images (default oracle)"
    )
    ap.add_argument(
        "--goalgen", default="default", help="goal generator for --goal-source generated: default or a run folder"
    )
    add_out_option(ap, RESULTS / "grasp_tracking")
    args = ap.parse_args()
    env = TabletopEnv(EnvConfig(variant="A"))
    seeds = list(range(100, 100 + args.resets))
    expert = closing_positions(env, ExpertAgent, args.task, seeds)
    rows = {"expert": tracking(expert["closed"], expert["block"]) | {"success": float(expert["success"].mean())}}
    for name, path in named_policies(args):
        factory = GRMGAgentFactory(path, args.goalgen, GRMGSettings(goal_source=args.goal_source))
        found = closing_positions(env, factory, args.task, seeds)
        rows[name] = tracking(found["closed"], found["block"]) | {"success": float(found["success"].mean())}
        for when in ("start", "close"):
            if f"estimate_{when}" in found:
                estimate = found[f"estimate_{when}"]
                rows[f"{name}: its grasp-point estimate at the {when}"] = tracking(estimate, found["block"])
        print(name, rows[name], flush=True)
    env.close()
    lines = [
        f"# Where the gripper first closes, against the block ({args.task}, A, {args.resets} resets from seed 100, "
        f"{args.goal_source} goals)",
        "",
        f"`python benchmarks/studies/grasp_tracking.py --task {args.task} --resets {args.resets} "
        f"--goal-source {args.goal_source} "
        + ("" if args.goalgen == "default" else f"--goalgen {shown(args.goalgen)} ")
        + " ".join(f'--policy "{p}"' for p in args.policy)
        + "` (policies other than default are run folders by name)",
        "",
        "Slope of the closing position on the block position (1: follows the block, 0: ignores it) and mean "
        "absolute error, per table axis; x points from the robot towards the static camera. Success: the task done "
        f"within {MAX_STEPS} steps.",
        "",
        "| policy | slope x | error x (cm) | slope y | error y (cm) | success |",
        "|---|---|---|---|---|---|",
        *(
            f"| {n} | {r['slope_x']:.2f} | {r['error_x_cm']:.1f} | {r['slope_y']:.2f} | {r['error_y_cm']:.1f} | "
            + (f"{r['success']:.0%} |" if "success" in r else "- |")
            for n, r in rows.items()
        ),
        "",
        f"The blocks' positions spread by {rows['expert']['block_spread_x_cm']:.1f} cm in x and "
        f"{rows['expert']['block_spread_y_cm']:.1f} cm in y (standard deviation over the resets).",
    ]
    meta = {"task": args.task, "resets": args.resets, "goal_source": args.goal_source, "seeds": seeds, "rows": rows,
            "goalgen": shown(args.goalgen)}  # fmt: skip
    save(args.out, "\n".join(lines) + "\n", meta)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
