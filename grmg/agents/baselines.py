"""The random floor of the benchmark; the other baseline, the scripted expert, is in grmg.sim.expert
(data generation drives it too). The interface itself is :class:`grmg.sim.runner.Agent`."""

from __future__ import annotations

import numpy as np

from grmg.sim.env import MAX_DPOS, MAX_DROT, Observation, TabletopEnv
from grmg.sim.tasks import Task


class RandomAgent:
    """Uniform random actions within the action limits: the floor of the benchmark."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def start_task(self, task: Task, instruction: str, env: TabletopEnv) -> None:
        pass

    def act(self, obs: Observation) -> np.ndarray:
        limits = np.array([MAX_DPOS] * 3 + [MAX_DROT] * 3)
        return np.concatenate([self.rng.uniform(-limits, limits), [float(self.rng.random() < 0.5)]])
