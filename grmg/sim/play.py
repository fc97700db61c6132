"""Play mode: the expert doing a long random sequence of feasible tasks back to back, without
episode boundaries or labels (CALVIN's unlabelled play data)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grmg.sim.env import TabletopEnv
from grmg.sim.expert import ExpertAgent
from grmg.sim.runner import DEFAULT_MAX_STEPS, StepCallback, SubtaskResult, run_subtask
from grmg.sim.tasks import facts_from_world, feasible_tasks


@dataclass
class PlaySegment:
    result: SubtaskResult
    start_step: int  # control step (since the play's start) at which the segment began


def play(
    env: TabletopEnv,
    n_tasks: int,
    seed: int = 0,
    on_step: StepCallback | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> list[PlaySegment]:
    """Run ``n_tasks`` expert tasks in a row from the env's current state. Each next task is drawn
    from those feasible in the *actual* state reached (a failed attempt simply leaves the scene
    where it is). Returns the segments, for hindsight labelling; play itself carries no labels."""
    rng = np.random.default_rng(seed)
    agent = ExpertAgent(seed)
    segments: list[PlaySegment] = []
    step = 0
    last: str | None = None
    for _ in range(n_tasks):
        options = [t for t in feasible_tasks(facts_from_world(env.world_state())) if t.name != last]
        if not options:
            break
        task = options[int(rng.integers(len(options)))]
        result = run_subtask(env, agent, task, max_steps=max_steps, on_step=on_step)
        segments.append(PlaySegment(result, step))
        step += result.steps
        last = task.name
    return segments
