"""Does the `cpu` policy learn something that acts? Train it on scripted demonstrations through
`grmg train policy`, then run it closed-loop in the simulator from fresh resets.

    MUJOCO_GL=egl python benchmarks/studies/policy_learning.py [--steps 800] [--episodes-per-task 10] [--out DIR]

The goal image is an *oracle*: the final frame of the scripted expert's demonstration from the same
reset (restored with the simulator's exact state save/restore), not a generated one. That isolates
the policy from the goal generator; GR-MG's full agent (grmg/agents) replaces it with generated goals.
Only the chunk's first action is executed and the policy re-plans every step, as GR-MG does. Success is
the task's own predicate. The same resets are run by the untrained network (same config, its initial
weights) as the chance baseline: some tasks (closing the drawer) can succeed by a lucky push.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

from grmg.cli import main as cli_main
from grmg.generation import GenerateConfig, generate
from grmg.policy import Policy, PolicyModel
from grmg.sim.demos import SetupFailed, demonstrate
from grmg.sim.env import EnvConfig, Observation, TabletopEnv
from grmg.sim.runner import Agent, run_subtask
from grmg.sim.tasks import TASKS, Task

IMAGE_SIZE = 64  # recorded and rendered size
DEFAULT_TASKS = "open_drawer,close_drawer,slide_door_left,slide_door_right,turn_on_light,turn_off_light"


class PolicyAgent:
    """The Agent protocol over `Policy.act` with a fixed goal image: the history restarts each subtask."""

    name = "policy"

    def __init__(self, policy: Policy, goal: np.ndarray) -> None:
        self.policy, self.goal = policy, goal
        h = policy.config.history
        self.static, self.wrist, self.states = deque(maxlen=h), deque(maxlen=h), deque(maxlen=h)
        self.instruction = ""

    def start_task(self, task: Task, instruction: str, env: TabletopEnv) -> None:
        self.instruction = instruction
        for hist in (self.static, self.wrist, self.states):
            hist.clear()

    def act(self, obs: Observation) -> np.ndarray:
        self.static.append(obs.images["static"])
        self.wrist.append(obs.images["wrist"])
        self.states.append(obs.state_vector())
        chunk, _ = self.policy.act(
            np.stack(self.static), np.stack(self.wrist), np.stack(self.states), self.instruction, self.goal
        )
        return chunk[0]


def evaluate(policy: Policy, tasks: list[str], seeds: range, variant: str, max_steps: int) -> dict[str, list[bool]]:
    """The policy given the oracle goal image, on each task from each reset seed."""
    return evaluate_agents({"policy": lambda goal, _seed: PolicyAgent(policy, goal)}, tasks, seeds, variant, max_steps)[
        "policy"
    ]


def evaluate_agents(
    agents: dict[str, Callable[[np.ndarray, int], Agent]], tasks: list[str], seeds: range, variant: str, max_steps: int
) -> dict[str, dict[str, list[bool]]]:
    """Each agent, made from (oracle goal image, seed), on the same initial states: the state the scripted
    expert's demonstration starts from (after its unrecorded setup), restored exactly for every agent."""
    env = TabletopEnv(EnvConfig(variant=variant, image_size=IMAGE_SIZE))  # act resizes, as the dataset does
    results: dict[str, dict[str, list[bool]]] = {a: {t: [] for t in tasks} for a in agents}
    for name in tasks:
        for seed in seeds:
            start: list = []

            def record(obs: Observation, action: np.ndarray, start: list = start) -> None:
                if not start:  # the first step after the (unrecorded) setup: the task's initial state
                    start.append(env.get_state())

            try:
                expert = demonstrate(env, TASKS[name], seed, on_step=record)
            except SetupFailed:
                continue
            goal = env.observe().images["static"]
            outcome = []
            for agent_name, make in agents.items():
                env.set_state(start[0])
                ok = run_subtask(env, make(goal, seed), TASKS[name], max_steps=max_steps).success
                results[agent_name][name].append(ok)
                outcome.append(f"{agent_name} {ok}")
            print(
                f"  {name} seed {seed}: expert {expert.success} ({expert.steps} steps), {', '.join(outcome)}",
                flush=True,
            )
    env.close()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default=DEFAULT_TASKS)
    parser.add_argument("--episodes-per-task", type=int, default=10)
    parser.add_argument("--steps", type=int, default=800)
    parser.add_argument("--config", default="cpu")
    parser.add_argument("--eval-seeds", type=int, default=5)
    parser.add_argument("--variant", default="A", help="evaluation variant (training uses A, B, C)")
    parser.add_argument("--max-steps", type=int, default=80)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (one is faster on shared cores)")
    parser.add_argument("--out", type=Path, default=Path("policy-learning"), help="data and run folder")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    tasks = args.tasks.split(",")
    data, run = args.out / "recordings", args.out / "run"
    if not data.exists():
        generate(
            GenerateConfig(
                out=data, episodes=len(tasks) * args.episodes_per_task, tasks=tuple(tasks), image_size=IMAGE_SIZE
            )
        )
    start = time.perf_counter()
    cli_main(["train", "policy", "--data", str(data), "--out", str(run), "--config", args.config,
              "--steps", str(args.steps), "--quiet"])  # fmt: skip
    train_s = time.perf_counter() - start
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    policy = Policy.load(run / "checkpoints" / f"step_{args.steps:08d}")
    seeds = range(10_000, 10_000 + args.eval_seeds)  # resets never used for the training data
    results = evaluate(policy, tasks, seeds, args.variant, args.max_steps)
    torch.manual_seed(0)
    untrained = Policy(PolicyModel(policy.config))
    baseline = evaluate(untrained, tasks, seeds, args.variant, args.max_steps)
    summary = {
        "config": args.config,
        "steps": args.steps,
        "train_minutes": train_s / 60,
        "loss_first": log[0]["loss"],
        "loss_last": log[-1]["loss"],
        "arm_last": log[-1].get("arm"),
        "variant": args.variant,
        "success": {t: float(np.mean(r)) if r else None for t, r in results.items()},
        "success_mean": float(np.mean([ok for r in results.values() for ok in r])),
        "untrained_success": {t: float(np.mean(r)) if r else None for t, r in baseline.items()},
        "untrained_success_mean": float(np.mean([ok for r in baseline.values() for ok in r])),
    }
    print(json.dumps(summary, indent=1))
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
