"""CALVIN-style evaluation: chains of 5 feasible tasks, each given only after the previous one
succeeded; report the success rate of 1..5 tasks in a row and the average length."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm import tqdm

from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.runner import DEFAULT_MAX_STEPS, Agent, SubtaskResult, run_subtask
from grmg.sim.tasks import facts_from_world, sample_chain

CHAIN_LENGTH = 5


@dataclass
class ChainResult:
    seed: int
    tasks: list[str]
    subtasks: list[SubtaskResult]

    @property
    def completed(self) -> int:
        """Tasks done in a row before the first failure."""
        return next((i for i, r in enumerate(self.subtasks) if not r.success), len(self.subtasks))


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
        tasks = "\n".join(
            f"  {name:32s} {int(v['successes']):4d}/{int(v['attempts']):<4d} {100 * v['rate']:6.1f}%"
            for name, v in sorted(self.per_task.items())
        )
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


def run_chain(
    env: TabletopEnv,
    agent: Agent,
    seed: int,
    instructions: dict[str, str] | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> ChainResult:
    """Reset from ``seed``, sample a feasible chain from the reached state, run until a failure."""
    env.reset(seed)
    chain = sample_chain(facts_from_world(env.world_state()), np.random.default_rng(seed), CHAIN_LENGTH)
    results = []
    for task in chain:
        instruction = (instructions or {}).get(task.name, task.instructions[0])
        results.append(run_subtask(env, agent, task, instruction, max_steps))
        if not results[-1].success:
            break
    return ChainResult(seed, [t.name for t in chain], results)


def evaluate(
    make_agent: Callable[[int], Agent],
    variant: str = "D",
    chains: int = 100,
    seed: int = 0,
    max_steps: int = DEFAULT_MAX_STEPS,
    instructions: dict[str, str] | None = None,
    env_config: EnvConfig | None = None,
    progress: bool = True,
) -> EvalReport:
    """Evaluate the agent made by ``make_agent(seed)`` on ``chains`` chains of ``variant``.
    Chain i uses seed ``seed + i`` for both the reset and the chain, so any two agents evaluated
    with the same seed face the same scenes and the same task sequences."""
    config = env_config or EnvConfig(variant=variant, render=False)
    env = TabletopEnv(config)
    agent = make_agent(seed)
    started = time.perf_counter()
    results: list[ChainResult] = []
    bar = tqdm(range(chains), desc=f"eval {agent.name} on {variant}", disable=not progress, unit="chain")
    for i in bar:
        results.append(run_chain(env, agent, seed + i, instructions, max_steps))
        bar.set_postfix(avg_len=f"{np.mean([r.completed for r in results]):.2f}")
    rates, avg_len, per_task = summarise(results)
    settings = {"seed": seed, "max_steps": max_steps, "control_hz": config.control_hz, "instructions": instructions}
    return EvalReport(
        agent.name, variant, chains, rates, avg_len, per_task, settings, time.perf_counter() - started, results
    )
