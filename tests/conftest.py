import os

os.environ.setdefault("MUJOCO_GL", "egl")
# One torch thread per process: on a 2-core machine two intra-op threads slowed the tiny models'
# training ~20x whenever anything else ran (the browser, a subprocess, another test run). Subprocesses
# the tests start (DDP, SIGKILL tests) inherit it.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest

from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.world import BlockState, WorldState


@pytest.fixture(scope="session")
def env_cache():
    cache: dict[tuple, TabletopEnv] = {}

    def get(variant: str = "A", render: bool = False, image_size: int = 128, embodiment: str = "arm") -> TabletopEnv:
        key = (variant, render, image_size, embodiment)
        if key not in cache:
            config = EnvConfig(variant=variant, render=render, image_size=image_size, embodiment=embodiment)
            cache[key] = TabletopEnv(config)
        return cache[key]

    yield get
    for env in cache.values():
        env.close()


def world(variant: str = "A", **overrides) -> WorldState:
    """A hand-made world state: blocks spread on the table, drawer closed, door right, lamp off."""
    blocks = {
        "red": BlockState(np.array([0.45, -0.08, 0.02])),
        "green": BlockState(np.array([0.45, 0.0, 0.02])),
        "blue": BlockState(np.array([0.45, 0.08, 0.02])),
    }
    ws = WorldState(variant=variant, blocks=blocks)
    for key, value in overrides.items():
        setattr(ws, key, value)
    return ws
