"""The agent interface, and running one subtask closed-loop: the unit that chain evaluation,
play and data generation are built from.

An agent is told each subtask's instruction (and, for privileged agents such as the scripted
expert, the task and the environment), then asked for one 7-D action per control step. Learned
agents must only use the instruction and the observation; they can also be given a free-form
instruction with no task behind it (``task=None``: nothing decides success, the run lasts max_steps).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from grmg.sim.env import Observation, TabletopEnv
from grmg.sim.tasks import Task, facts_from_world


class Agent(Protocol):
    name: str

    def start_task(self, task: Task | None, instruction: str, env: TabletopEnv) -> None: ...

    def act(self, obs: Observation) -> np.ndarray: ...


DEFAULT_MAX_STEPS = 150  # 15 s at 10 Hz, CALVIN's 360 steps at 30 Hz give 12 s

StepCallback = Callable[[Observation, np.ndarray], None]


@dataclass
class SubtaskResult:
    task: str
    instruction: str
    success: bool
    steps: int


def run_subtask(
    env: TabletopEnv,
    agent: Agent,
    task: Task | None,
    instruction: str | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    on_step: StepCallback | None = None,
    obs: Observation | None = None,
    perturb: Callable[[np.ndarray], np.ndarray] | None = None,
) -> SubtaskResult:
    """Let ``agent`` act until the task's success predicate holds or ``max_steps`` pass.
    ``on_step(obs, action)`` sees every observation with the action taken from it. Without a task
    the instruction is required and the run always lasts ``max_steps`` (and does not succeed).
    ``perturb`` turns the agent's action into the one executed (``grmg.sim.perturb``); ``on_step``
    still sees the agent's own."""
    if task is None and not instruction:
        raise ValueError("run_subtask needs a task or an instruction")
    instruction = instruction or task.instructions[0]  # type: ignore[union-attr]
    name = task.name if task is not None else ""
    start = env.world_state()
    obs = obs or env.observe()
    agent.start_task(task, instruction, env)
    for step in range(1, max_steps + 1):
        action = agent.act(obs)
        if on_step is not None:
            on_step(obs, action)
        obs = env.step(action if perturb is None else perturb(action))
        if task is not None and task.success(start, env.world_state()):
            return SubtaskResult(name, instruction, True, step)
    return SubtaskResult(name, instruction, False, max_steps)


def reset_for(env: TabletopEnv, task: Task, seed: int, tries: int = 100) -> int:
    """Reset to the first seed from ``seed`` on whose scene ``task`` is feasible (e.g. "open the
    drawer" needs a closed drawer); returns that seed."""
    for s in range(seed, seed + tries):
        env.reset(s)
        if task.precondition(facts_from_world(env.world_state())):
            return s
    raise ValueError(f"task {task.name!r} is not feasible from any reset with seeds {seed}..{seed + tries - 1}")
