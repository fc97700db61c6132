"""Closed-loop speed of the GR-MG agent on this machine: control steps per second with and without
goal generation, where the time goes, and chains per hour.

    MUJOCO_GL=egl python benchmarks/speed/agent_speed.py [--configs default,tiny,cpu] [--steps 60] [--chains 2]
        [--threads 1] [--out STEM] [--quick]

``default`` is the shipped agent: the checkpoints in grmg/pretrained/default with the sampling
settings they store. The named configurations are untrained (speed does not depend on the weights):
the policy and the goal generator of each, on the CPU. Every mode runs the real loop (simulator step, rendering both
cameras at 128 px, resizing, the agent) on a free-form instruction for --steps steps:

- ``goal every n``: the agent as evaluated, n = N - 1 = 6 (default) and n = N // 2 = 3;
- ``fixed goal``: one goal per subtask (n = 0), so only the first step pays for diffusion;
- ``no goal input``: a policy without the goal image input (the ablation): no diffusion at all.

Time is split into diffusion (``GoalGenerator.generate``), policy (``Policy.act``) and the rest
(simulation, rendering, bookkeeping). Chains per hour are then measured on --chains real chains with
the default agent (an untrained agent fails its first subtask after 150 steps, which is what a
chain costs at the low end) and extrapolated to a chain of five successful subtasks at the scripted
expert's pace (its mean steps per chain on the same seeds).
The "vs fixed goal" column is each mode's rate over the fixed-goal rate of the same configuration,
measured in the same process. Writes benchmarks/results/agent_speed.{md,json} unless --out says otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
import torch
from report import RESULTS, add_out_option, parse_args, save, settings

from grmg.agents.grmg_agent import GRMGAgent, GRMGSettings
from grmg.evaluation.chains import evaluate
from grmg.goalgen import GoalDiffusion, GoalGenerator
from grmg.goalgen import get_config as goalgen_config
from grmg.policy import Policy, PolicyModel
from grmg.policy import get_config as policy_config
from grmg.pretrained import resolve
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.expert import ExpertAgent
from grmg.sim.runner import run_subtask

IMAGE_SIZE = 128
INSTRUCTION = "open the drawer"


class Timed:
    """Accumulates the wall time of one method of a model (the object is otherwise left as it is)."""

    def __init__(self, obj, method: str) -> None:
        self.seconds, self.calls = 0.0, 0
        inner = getattr(obj, method)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0
                self.calls += 1

        setattr(obj, method, timed)


def models(name: str, goal_input: bool = True) -> tuple[Policy, GoalGenerator]:
    """The shipped checkpoints for "default" (their goal-free twin untrained), else untrained models."""
    torch.manual_seed(0)
    if name == "default":
        policy = Policy.load(resolve(name, "policy"))
        if not goal_input:
            policy = Policy(PolicyModel(policy.config.with_(use_goal_image=False)))
        return policy, GoalGenerator.from_checkpoint(resolve(name, "goalgen"), device="cpu")
    pc = policy_config(name).with_(use_goal_image=goal_input)
    return Policy(PolicyModel(pc)), GoalGenerator(GoalDiffusion(goalgen_config(name)), device="cpu")


def run_mode(env: TabletopEnv, name: str, n: int | None, goal_input: bool, steps: int) -> dict:
    policy, gen = models(name, goal_input)
    diffusion, acting = Timed(gen, "generate"), Timed(policy, "act")
    agent = GRMGAgent(policy, gen if goal_input else None, GRMGSettings(regenerate_every=n))
    env.reset(0)
    run_subtask(env, agent, None, INSTRUCTION, max_steps=1)  # warm-up: first forward passes, text cache
    diffusion.seconds = acting.seconds = 0.0
    diffusion.calls = acting.calls = 0
    env.reset(1)
    t0 = time.perf_counter()
    run_subtask(env, agent, None, INSTRUCTION, max_steps=steps)
    wall = time.perf_counter() - t0
    return {
        "steps_per_s": steps / wall,
        "ms_per_step": 1000 * wall / steps,
        "goals": diffusion.calls,
        "ms_per_goal": 1000 * diffusion.seconds / max(1, diffusion.calls),
        "ms_policy_per_step": 1000 * acting.seconds / steps,
        "share_diffusion": diffusion.seconds / wall,
        "share_policy": acting.seconds / wall,
        "share_rest": 1 - (diffusion.seconds + acting.seconds) / wall,
    }


def chains_per_hour(name: str, chains: int, expert_steps: float) -> dict:
    policy, gen = models(name)
    config = EnvConfig("D", IMAGE_SIZE, render=True)
    report = evaluate(lambda s: GRMGAgent(policy, gen, GRMGSettings(seed=s)), chains=chains, env_config=config,
                      progress=False)  # fmt: skip
    steps = sum(s.steps for r in report.results for s in r.subtasks)
    per_step = report.wall_s / steps
    return {
        "measured_chains": chains,
        "measured_steps": steps,
        "measured_chains_per_hour": 3600 * chains / report.wall_s,
        "successful_chain_steps": expert_steps,
        "successful_chains_per_hour": 3600 / (per_step * expert_steps),
    }


def expert_chain_steps(chains: int) -> float:
    report = evaluate(ExpertAgent, chains=chains, progress=False)
    return float(np.mean([sum(s.steps for s in r.subtasks) for r in report.results]))


MODES = (("goal every n=6 (N-1)", 6, True), ("goal every n=3 (N//2)", 3, True), ("fixed goal (n=0)", 0, True),
         ("no goal input", None, False))  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configs", default="default,tiny,cpu", help="default (shipped) and/or named configs")
    parser.add_argument("--steps", type=int, default=60, help="timed control steps per mode")
    parser.add_argument("--chains", type=int, default=2, help="real chains timed per configuration")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the eval default is 1 per process)")
    add_out_option(parser, RESULTS / "agent_speed")
    args = parse_args(parser, quick={"steps": 30, "chains": 1})
    torch.set_num_threads(args.threads)
    env = TabletopEnv(EnvConfig("D", IMAGE_SIZE, render=True))
    expert_steps = expert_chain_steps(10)
    rows: dict[str, dict] = {}
    for name in args.configs.split(","):
        rows[name] = {"modes": {}}
        for label, n, goal_input in MODES:
            rows[name]["modes"][label] = r = run_mode(env, name, n, goal_input, args.steps)
            print(f"{name:5s} {label:24s} {r['steps_per_s']:7.1f} steps/s  {r['ms_per_goal']:7.1f} ms/goal  "
                  f"policy {r['ms_policy_per_step']:6.1f} ms/step  diffusion {100 * r['share_diffusion']:4.1f}%",
                  flush=True)  # fmt: skip
        rows[name]["chains"] = c = chains_per_hour(name, args.chains, expert_steps)
        print(f"{name:5s} chains/h: {c['measured_chains_per_hour']:.0f} measured ({c['measured_steps']} steps in "
              f"{c['measured_chains']} chains), {c['successful_chains_per_hour']:.0f} for 5 successes of "
              f"{expert_steps:.0f} steps", flush=True)  # fmt: skip
    meta = {"threads": args.threads, "steps": args.steps, "image_size": IMAGE_SIZE, "cpu_count": os.cpu_count(),
            "load_avg": os.getloadavg()}  # fmt: skip
    lines = [
        "# GR-MG agent speed (closed loop, CPU)",
        "",
        f"{args.threads} torch thread(s), cameras rendered at {IMAGE_SIZE} px, `default`: the shipped checkpoints, "
        "the named configs: untrained weights, "
        f"{args.steps} timed steps per mode; load average at the end {meta['load_avg'][0]:.1f} on "
        f"{meta['cpu_count']} cores (shared machine). `python benchmarks/speed/agent_speed.py`",
        "",
        "| config | mode | steps/s | vs fixed goal | ms/step | goals | ms/goal | policy ms/step | diffusion | policy "
        "| sim+rest |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, row in rows.items():
        fixed = row["modes"]["fixed goal (n=0)"]["steps_per_s"]
        for label, r in row["modes"].items():
            r["vs_fixed_goal"] = r["steps_per_s"] / fixed
            lines.append(
                f"| {name} | {label} | {r['steps_per_s']:.1f} | {r['vs_fixed_goal']:.2f} | {r['ms_per_step']:.1f} | "
                f"{r['goals']} | "
                f"{r['ms_per_goal']:.1f} | {r['ms_policy_per_step']:.1f} | {100 * r['share_diffusion']:.0f}% | "
                f"{100 * r['share_policy']:.0f}% | {100 * r['share_rest']:.0f}% |"
            )
    head = "| config | chains/h measured (failing at 150 steps) | steps | chains/h, 5 successes at the expert's pace |"
    lines += ["", head, "|---|---|---|---|"]
    for name, row in rows.items():
        c = row["chains"]
        lines.append(f"| {name} | {c['measured_chains_per_hour']:.0f} | {c['measured_steps']} | "
                     f"{c['successful_chains_per_hour']:.0f} ({c['successful_chain_steps']:.0f} steps) |")  # fmt: skip
    save(args.out, "\n".join(lines) + "\n", {"settings": settings(args), "meta": meta, "configs": rows})


if __name__ == "__main__":
    main()
