"""Our harness's agent over a LeRobot policy checkpoint: the adapter of benchmarks/studies/lerobot_act.py.

``LeRobotAgentFactory`` is a ``make_agent(seed)`` for ``grmg.evaluation.tasks.evaluate_tasks`` and
``grmg.evaluation.chains.evaluate``. Each process that uses it starts its own
``benchmarks/studies/lerobot_venv/act_server.py`` (the side environment's Python, which has LeRobot
and its torch) on first use: the factory pickles without its server, so ``--workers N`` gives every
worker process its own server, and a worker's server ends when the worker does (its stdin closes).

Images. The export that trained the policy resized our recordings' frames with
``grmg.images.resize_square`` (area averaging) to the size in its ``meta/info.json``; the agent
does the same to what the simulator renders at the recordings' size, so the policy sees frames made
exactly as its training frames were (less the video codec). Rendering straight at the small size
would not: MuJoCo at 64 px differs from 128 px area-averaged to 64 px by up to 47 of 255 at edges
(37-39 dB), a shift a from-scratch encoder has never seen; it is also what our own GR-MG agent does
(it renders at 128 px and resizes for its 64 px cameras).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
from lerobot_check import venv_python

from grmg.images import resize_square
from grmg.sim.env import Observation, TabletopEnv
from grmg.sim.tasks import Task

SERVER = Path(__file__).parent / "lerobot_venv" / "act_server.py"


def side_env(threads: int) -> dict[str, str]:
    """The side environment's process environment: offline, none of our PYTHONPATH, ``threads`` torch threads."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", WANDB_MODE="disabled", OMP_NUM_THREADS=str(threads))
    return env


class LeRobotServer:
    """The side-environment process that holds one LeRobot policy checkpoint."""

    def __init__(self, venv: Path, checkpoint: Path, threads: int = 1) -> None:
        cmd = [str(venv_python(venv)), str(SERVER), str(checkpoint)]
        self.process = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=side_env(threads))
        hello = self._read()
        if not hello.get("ready"):
            raise RuntimeError(f"{SERVER} did not start: {hello}")

    def _read(self) -> dict:
        assert self.process.stdout is not None
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError(f"{SERVER} exited (status {self.process.poll()}); its stderr says why")
        return json.loads(line)

    def request(self, header: dict, payload: bytes = b"") -> dict:
        assert self.process.stdin is not None
        self.process.stdin.write((json.dumps(header) + "\n").encode() + payload)
        self.process.stdin.flush()
        return self._read()

    def close(self) -> None:
        if self.process.poll() is None:
            assert self.process.stdin is not None
            self.process.stdin.close()
            self.process.wait(timeout=30)


class LeRobotAgent:
    """Our harness's agent interface (``grmg.sim.runner.Agent``) over a ``LeRobotServer``: the
    policy's action queue is cleared at every subtask, as our GR-MG agent clears its history. The
    instruction is sent with every observation (LeRobot's processors expect a task), though ACT
    has no language input: it must tell tasks apart from the images and the state alone."""

    name = "lerobot-act"

    def __init__(self, server: LeRobotServer, image_size: int) -> None:
        self.server = server
        self.image_size = image_size
        self.instruction = ""

    def start_task(self, task: Task | None, instruction: str, env: TabletopEnv | None = None) -> None:
        self.instruction = instruction
        self.server.request({"cmd": "reset"})

    def act(self, obs: Observation) -> np.ndarray:
        static, wrist = (resize_square(obs.images[cam], self.image_size) for cam in ("static", "wrist"))
        header = {
            "cmd": "act",
            "size": list(static.shape[:2]),
            "state": obs.state_vector().astype(float).tolist(),
            "task": self.instruction,
        }
        payload = np.ascontiguousarray(static).tobytes() + np.ascontiguousarray(wrist).tobytes()
        answer = self.server.request(header, payload)
        return np.asarray(answer["action"], dtype=np.float64)


class LeRobotAgentFactory:
    """``make_agent(seed)``: one server per process for every attempt and chain (ACT is
    deterministic at inference, its VAE latent is zero, so the seed changes nothing on its side).
    ``image_size`` is the export's camera size, what the policy was trained on."""

    name = "lerobot-act"

    def __init__(self, venv: Path, checkpoint: Path, image_size: int, threads: int = 1) -> None:
        self.venv, self.checkpoint, self.image_size, self.threads = venv, checkpoint, image_size, threads
        self._server: LeRobotServer | None = None

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_server"} | {"_server": None}

    def __call__(self, seed: int) -> LeRobotAgent:
        if self._server is None:
            self._server = LeRobotServer(self.venv, self.checkpoint, self.threads)
        return LeRobotAgent(self._server, self.image_size)

    def close(self) -> None:
        """Stop this process's server (worker processes' servers stop with their workers)."""
        if self._server is not None:
            self._server.close()
            self._server = None
