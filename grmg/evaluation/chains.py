"""CALVIN-style evaluation: many chains (grmg.evaluation.chain), in this process or in workers;
report the success rate of 1..5 tasks in a row and the average length."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial

import numpy as np
from tqdm import tqdm

from grmg.evaluation.chain import CHAIN_LENGTH, ChainObserver, ChainResult, chain_job
from grmg.evaluation.parallel import run_jobs
from grmg.sim.env import EnvConfig
from grmg.sim.runner import DEFAULT_MAX_STEPS, Agent
from grmg.sim.variants import HELD_OUT_VARIANT


@dataclass
class EvalReport:
    agent: str
    variant: str
    chains: int
    success_rates: list[float]  # P(first k tasks all succeed), k = 1..5
    avg_len: float
    per_task: dict[str, dict[str, float]]
    settings: dict
    wall_s: float
    results: list[ChainResult] = field(default_factory=list)

    def to_json(self) -> dict:
        d = asdict(self)
        d["results"] = [
            {"seed": r.seed, "tasks": r.tasks, "completed": r.completed, "subtasks": [asdict(s) for s in r.subtasks]}
            for r in self.results
        ]
        return d

    def table(self) -> str:
        head = "tasks in a row " + "".join(f"{k:>8d}" for k in range(1, CHAIN_LENGTH + 1))
        row = "success rate   " + "".join(f"{100 * r:7.1f}%" for r in self.success_rates)
        tasks = per_task_lines(dict(sorted(self.per_task.items())))
        return (
            f"CALVIN-style evaluation: agent={self.agent} variant={self.variant} chains={self.chains}\n"
            f"{head}\n{row}\naverage length: {self.avg_len:.2f} (of {CHAIN_LENGTH})\n"
            f"per task (attempted when reached in a chain):\n{tasks}\n"
            f"wall time: {self.wall_s:.1f} s"
        )


def summarise(results: list[ChainResult]) -> tuple[list[float], float, dict[str, dict[str, float]]]:
    n = max(1, len(results))
    lengths = np.array([r.completed for r in results])
    rates = [float((lengths >= k).sum() / n) for k in range(1, CHAIN_LENGTH + 1)]
    per_task: dict[str, dict[str, float]] = {}
    for r in results:
        for s in r.subtasks:
            v = per_task.setdefault(s.task, {"attempts": 0, "successes": 0, "rate": 0.0})
            v["attempts"] += 1
            v["successes"] += int(s.success)
    for v in per_task.values():
        v["rate"] = v["successes"] / v["attempts"]
    return rates, float(lengths.mean()) if len(results) else 0.0, per_task


def per_task_lines(per_task: dict[str, dict[str, float]]) -> str:
    """The per-task rows of a report's table: name, successes/attempts, rate."""
    return "\n".join(
        f"  {name:32s} {int(v['successes']):4d}/{int(v['attempts']):<4d} {100 * v['rate']:6.1f}%"
        for name, v in per_task.items()
    )


def run_settings(
    config: EnvConfig, seed: int, max_steps: int, instructions: dict | None, workers: int, tasks: list[str] | None
) -> dict:
    """What a report records about how it was run (chains and single tasks alike)."""
    return {
        "seed": seed,
        "max_steps": max_steps,
        "control_hz": config.control_hz,
        "image_size": config.image_size if config.render else None,
        "instructions": instructions,
        "workers": workers,
        "tasks": tasks,
    }


def variant_config(variant: str, env_config: EnvConfig | None) -> EnvConfig:
    """The simulator config of a run on ``variant``: ``env_config`` where given, else one that does
    not render. A given config must be of ``variant``: the report names ``variant``, and a report that
    names another variant than it ran on pairs with the wrong resets."""
    if env_config is None:
        return EnvConfig(variant=variant, render=False)
    if env_config.variant != variant:
        raise ValueError(f"variant {variant!r} but env_config.variant {env_config.variant!r}: give both the same")
    return env_config


def agent_name(make_agent: Callable[[int], Agent]) -> str:
    """An agent class's or factory's ``name`` (the report's), without building an agent."""
    return str(getattr(make_agent, "name", getattr(make_agent, "__name__", "agent")))


def evaluate(
    make_agent: Callable[[int], Agent],
    variant: str = HELD_OUT_VARIANT,
    chains: int = 100,
    seed: int = 0,
    max_steps: int = DEFAULT_MAX_STEPS,
    instructions: dict[str, str] | None = None,
    env_config: EnvConfig | None = None,
    progress: bool = True,
    workers: int = 1,
    observer: ChainObserver | None = None,
    tasks: list[str] | None = None,
) -> EvalReport:
    """Evaluate the agents made by ``make_agent`` on ``chains`` chains of ``variant``.

    Chain i uses seed ``seed + i`` for the reset, the chain and its own agent, ``make_agent(seed + i)``:
    any two agents evaluated with the same seed face the same scenes and task sequences, and a chain's
    outcome depends on nothing but its seed, so ``workers`` processes (each with its own simulator,
    and its own models when ``make_agent`` is a factory) give the same report as one. ``tasks``
    restricts every chain to those tasks."""
    config = variant_config(variant, env_config)
    seeds = [seed + i for i in range(chains)]
    name = agent_name(make_agent)
    started = time.perf_counter()
    bar = tqdm(total=chains, desc=f"eval {name} on {variant}", disable=not progress, unit="chain")
    results: list[ChainResult] = []
    job = partial(chain_job, instructions=instructions, max_steps=max_steps, observer=observer, tasks=tasks)
    for result in run_jobs(job, make_agent, config, seeds, workers):
        results.append(result)
        bar.update()
        bar.set_postfix(avg_len=f"{np.mean([r.completed for r in results]):.2f}")
    bar.close()
    results.sort(key=lambda r: r.seed)
    rates, avg_len, per_task = summarise(results)
    settings = run_settings(config, seed, max_steps, instructions, workers, tasks)
    return EvalReport(name, variant, chains, rates, avg_len, per_task, settings, time.perf_counter() - started, results)
