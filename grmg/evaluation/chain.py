"""One CALVIN-style chain: 5 feasible tasks sampled from the reset scene, each given only after the
previous one succeeded. ``grmg.evaluation.chains`` runs many of them (here or in worker processes,
``grmg.evaluation.parallel``) and reports the rates; both import this module, not each other."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from grmg.sim.env import Observation, TabletopEnv
from grmg.sim.runner import DEFAULT_MAX_STEPS, Agent, SubtaskResult, run_subtask
from grmg.sim.tasks import Task, facts_from_world, sample_chain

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


class ChainObserver(Protocol):
    """Sees a chain as it runs (the Rerun recorder of ``grmg eval --rerun`` is one). One observer may
    see many chains, one after another, in whichever process runs them."""

    def start_chain(self, seed: int, tasks: list[Task], env: TabletopEnv) -> None: ...

    def start_subtask(self, index: int, task: Task, instruction: str, agent: Agent) -> None: ...

    def on_step(self, obs: Observation, action: np.ndarray) -> None: ...

    def end_subtask(self, result: SubtaskResult) -> None: ...

    def end_chain(self, result: ChainResult) -> None: ...


def run_chain(
    env: TabletopEnv,
    agent: Agent,
    seed: int,
    instructions: dict[str, str] | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    observer: ChainObserver | None = None,
    tasks: list[str] | None = None,
) -> ChainResult:
    """Reset from ``seed``, sample a feasible chain from the reached state, run until a failure.
    ``instructions`` maps task names to the phrasing given to the agent (default: the first one);
    ``tasks`` restricts the chain to these tasks (default: all)."""
    env.reset(seed)
    rng = np.random.default_rng(seed)
    chain = sample_chain(facts_from_world(env.world_state()), rng, CHAIN_LENGTH, names=tasks)
    if observer is not None:
        observer.start_chain(seed, chain, env)
    results = []
    for index, task in enumerate(chain):
        instruction = (instructions or {}).get(task.name, task.instructions[0])
        if observer is not None:
            observer.start_subtask(index, task, instruction, agent)
        on_step = observer.on_step if observer is not None else None
        results.append(run_subtask(env, agent, task, instruction, max_steps, on_step=on_step))
        if observer is not None:
            observer.end_subtask(results[-1])
        if not results[-1].success:
            break
    result = ChainResult(seed, [t.name for t in chain], results)
    if observer is not None:
        observer.end_chain(result)
    return result


def chain_job(
    env: TabletopEnv,
    make_agent: Callable[[int], Agent],
    seed: int,
    instructions: dict[str, str] | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    observer: ChainObserver | None = None,
    tasks: list[str] | None = None,
) -> ChainResult:
    """One chain with its own agent, ``make_agent(seed)``: the unit the workers run."""
    return run_chain(env, make_agent(seed), seed, instructions, max_steps, observer, tasks)
