"""Does the policy go where the block is? Where it first closes the gripper, against the block.

    MUJOCO_GL=egl python benchmarks/studies/grasp_tracking.py --runs RUNS \\
        --policy "shipped=default" --policy "keypoints=kp16" [--task lift_red_block] [--resets 16]

Success rates say *that* block tasks fail; this says *how*. For each policy, ``--resets`` feasible
resets of ``--task`` on variant A (seeds from 100, apart from the reported studies' 0..9 and the
variants study's 5000..), with oracle goals (the frame the scripted expert reaches, so a poor
generated goal cannot be the reason), up to 40 steps. At the first step the gripper command turns
from open to closed, the end effector's table position is compared with the block's position at
the start, per table axis: the slope of the closing position on the block position over the resets
(1: the policy follows the block; 0: it goes to the same place whatever the scene) and the mean
absolute error. The scripted expert is the reference row. Writes benchmarks/results/grasp_tracking.{md,json}.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
from report import RESULTS, add_out_option, add_policy_options, named_policies, save

from grmg.agents.factory import GRMGAgentFactory
from grmg.agents.grmg_agent import GRMGSettings
from grmg.evaluation.tasks import prepare_feasible
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.expert import ExpertAgent
from grmg.sim.runner import Agent, run_subtask
from grmg.sim.tasks import get_task

AXES = ("x", "y")
MAX_STEPS = 40


def closing_positions(env: TabletopEnv, make_agent, task_name: str, seeds: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) end-effector table positions at the first close and (N, 2) block positions at the start."""
    task = get_task(task_name)
    colour = task.color
    if colour is None:
        raise SystemExit(f"--task {task_name}: not a block task")
    closes, blocks = [], []
    for base in seeds:
        agent: Agent = make_agent(prepare_feasible(env, task, base))
        log: list[tuple[np.ndarray, np.ndarray, float]] = []

        def on_step(obs, action, log=log) -> None:
            log.append((obs.ee_pos[:2].copy(), env.world_state().blocks[colour].pos[:2].copy(), float(action[6])))

        run_subtask(env, agent, task, on_step=on_step, max_steps=MAX_STEPS)
        grip = np.array([g for _, _, g in log])
        closing = np.flatnonzero((grip[1:] < 0.5) & (grip[:-1] >= 0.5))
        at = closing[0] + 1 if len(closing) else len(log) - 1  # never closed: where it ended up
        closes.append(log[at][0])
        blocks.append(log[0][1])
    return np.array(closes), np.array(blocks)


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
    add_out_option(ap, RESULTS / "grasp_tracking")
    args = ap.parse_args()
    env = TabletopEnv(EnvConfig(variant="A"))
    seeds = list(range(100, 100 + args.resets))
    rows = {"expert": tracking(*closing_positions(env, ExpertAgent, args.task, seeds))}
    for name, path in named_policies(args):
        factory = GRMGAgentFactory(path, "default", GRMGSettings(goal_source="oracle"))
        rows[name] = tracking(*closing_positions(env, factory, args.task, seeds))
        print(name, rows[name], flush=True)
    env.close()
    lines = [
        f"# Where the gripper first closes, against the block ({args.task}, A, {args.resets} resets from seed 100, "
        "oracle goals)",
        "",
        f"`python benchmarks/studies/grasp_tracking.py --task {args.task} --resets {args.resets} "
        + " ".join(f'--policy "{p}"' for p in args.policy)
        + "` (policies other than default are run folders by name)",
        "",
        "Slope of the closing position on the block position (1: follows the block, 0: ignores it) and mean "
        "absolute error, per table axis; x points from the robot towards the static camera.",
        "",
        "| policy | slope x | error x (cm) | slope y | error y (cm) |",
        "|---|---|---|---|---|",
        *(
            f"| {n} | {r['slope_x']:.2f} | {r['error_x_cm']:.1f} | {r['slope_y']:.2f} | {r['error_y_cm']:.1f} |"
            for n, r in rows.items()
        ),
        "",
        f"The blocks' positions spread by {rows['expert']['block_spread_x_cm']:.1f} cm in x and "
        f"{rows['expert']['block_spread_y_cm']:.1f} cm in y (standard deviation over the resets).",
    ]
    save(args.out, "\n".join(lines) + "\n", {"task": args.task, "resets": args.resets, "seeds": seeds, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
