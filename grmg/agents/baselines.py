"""The floors of the benchmark: random actions, and blind replay of a demonstration; the ceiling, the
scripted expert, is in grmg.sim.expert (data generation drives it too). The interface itself is
:class:`grmg.sim.runner.Agent`."""

from __future__ import annotations

import numpy as np

from grmg.sim.demos import SetupFailed, demonstrate
from grmg.sim.env import MAX_DPOS, MAX_DROT, EnvConfig, Observation, TabletopEnv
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


class ReplayAgent:
    """Blind replay: the expert's actions from a demonstration of the same task recorded from another
    reset of the same variant, played open loop whatever the cameras show (then holding still). The
    floor a learnt policy has to beat: a policy that replays one trajectory per task scores this."""

    name = "replay"
    SEED_OFFSET = 7_000_000  # the demonstration's reset: far from any evaluation seed

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.actions: list[np.ndarray] = []
        self.step = 0

    def start_task(self, task: Task, instruction: str, env: TabletopEnv) -> None:
        recorder = _demo_env(env.config.variant)
        self.actions, self.step = [], 0
        for attempt in range(20):
            try:
                demonstrate(recorder, task, self.SEED_OFFSET + 1000 * self.seed + attempt, self._record)
                return
            except SetupFailed:
                self.actions = []
        raise RuntimeError(f"replay: no demonstration of {task.name} could be recorded on {env.config.variant}")

    def _record(self, _obs: Observation, action: np.ndarray) -> None:
        self.actions.append(np.array(action, dtype=float))

    def act(self, obs: Observation) -> np.ndarray:
        if self.step < len(self.actions):
            self.step += 1
            return self.actions[self.step - 1]
        hold = np.zeros(7)
        hold[6] = self.actions[-1][6] if self.actions else 1.0
        return hold


_DEMO_ENVS: dict[str, TabletopEnv] = {}  # one unrendered simulator per variant and process


def _demo_env(variant: str) -> TabletopEnv:
    if variant not in _DEMO_ENVS:
        _DEMO_ENVS[variant] = TabletopEnv(EnvConfig(variant=variant, render=False))
    return _DEMO_ENVS[variant]
