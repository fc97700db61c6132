"""One expert demonstration of a named task from a random reset.

Some tasks are not feasible from a fresh reset (``unstack_blocks`` needs a stack, placing needs an
open drawer). The expert first performs the shortest sequence of setup tasks that makes the task
feasible, unrecorded, then the task itself. Data generation and the expert-success benchmark both
go through here, so the success we report is the success of the demonstrations we store.
"""

from __future__ import annotations

import numpy as np

from grmg.sim.env import TabletopEnv
from grmg.sim.expert import ExpertAgent
from grmg.sim.perturb import ActionNoise
from grmg.sim.runner import DEFAULT_MAX_STEPS, StepCallback, SubtaskResult, run_subtask
from grmg.sim.tasks import Task, facts_from_world, plan_to

NOISE_STREAM = 7  # the perturbation's random stream, apart from the reset's and the expert's


class SetupFailed(RuntimeError):
    """The scene could not be brought into a state where the task is feasible."""


def prepare(env: TabletopEnv, task: Task, seed: int, max_steps: int = DEFAULT_MAX_STEPS) -> ExpertAgent:
    """Reset from ``seed`` and let the expert make ``task`` feasible (unrecorded); the expert it used.
    Single-task evaluation starts every agent from exactly this state."""
    env.reset(seed)
    agent = ExpertAgent(seed)
    setup = plan_to(facts_from_world(env.world_state()), task)
    if setup is None:
        raise SetupFailed(f"no setup sequence makes {task.name} feasible from seed {seed}")
    for pre in setup:
        if not run_subtask(env, agent, pre, max_steps=max_steps).success:
            raise SetupFailed(f"setup task {pre.name} failed before {task.name} (seed {seed})")
    if not task.precondition(facts_from_world(env.world_state())):
        raise SetupFailed(f"{task.name} still infeasible after setup {[t.name for t in setup]} (seed {seed})")
    return agent


def demonstrate(
    env: TabletopEnv,
    task: Task,
    seed: int,
    on_step: StepCallback | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    action_noise: float = 0.0,
) -> SubtaskResult:
    """The expert doing ``task`` after ``prepare``; with ``action_noise`` (metres per step) the arm
    executes perturbed actions while ``on_step`` sees the expert's own (``grmg.sim.perturb``)."""
    agent = prepare(env, task, seed, max_steps)
    noise = ActionNoise(action_noise, np.random.default_rng([seed, NOISE_STREAM])) if action_noise else None
    return run_subtask(env, agent, task, max_steps=max_steps, on_step=on_step, perturb=noise)
