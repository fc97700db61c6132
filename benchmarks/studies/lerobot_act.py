"""LeRobot's ACT as a peer on our benchmark: trained by LeRobot's own ``lerobot-train`` on our exported
demonstrations, evaluated in our harness through an agent that feeds it our observations.

    python benchmarks/studies/lerobot_act.py --data RECORDINGS [--tasks A,B] [--variants A,B,C]
        [--budget-min 48] [--steps 100000] [--batch-size 8] [--chunk 20] [--n-action-steps 10]
        [--lerobot-arg=--policy.dim_model=256 ...] [--variant D] [--chains 20] [--work DIR]
        [--venv ~/.cache/grmg-lerobot-venv] [--out STEM]

1. ``grmg data export --format lerobot`` of the ``full`` episodes of RECORDINGS (the selection given).
2. ``lerobot-train --policy.type=act`` in the side environment of benchmarks/studies/lerobot_check.py (built
   there), on the CPU, **from scratch**: ``--policy.pretrained_backbone_weights=null`` (no downloaded
   ResNet weights), the export's own image statistics (``--dataset.use_imagenet_stats=false``). It
   runs until ``--steps`` or the wall-clock ``--budget-min``, whichever comes first (stopped at the
   budget, the last checkpoint saved counts; ``--save-every`` steps apart).
3. ``LeRobotAgent`` (below) drives our simulator: each step it sends both camera images, the 15-D
   state and the instruction to ``benchmarks/studies/lerobot_venv/act_server.py`` running the checkpoint with
   LeRobot's pre/post-processors, and executes the 7-D action it answers. Chains of our harness
   (``grmg.evaluation.chains.evaluate``) on ``--variant``.

Writes OUT.json / OUT.md (default: print only). A 3-minute smoke run (``--budget-min 3 --steps 8
--save-every 4 --chains 2``, 20 demonstrations at 128 px) trained 8 steps in 2.3 min (12-17 s a step
for the default 52 M-parameter ACT, batch 8, on the 2 shared cores at load ~7), saved the checkpoint,
and ran 2 chains on D through the adapter in 67 s (~4.5 control steps/s): the pipeline works; the
numbers mean nothing at 8 steps.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
from lerobot_check import DEFAULT_VENV, ensure_venv, venv_python
from report import add_out_option, save, shown

from grmg.evaluation.chains import evaluate
from grmg.interop.lerobot import ExportConfig, export_lerobot
from grmg.sim.env import EnvConfig, Observation, TabletopEnv
from grmg.sim.tasks import Task

SERVER = Path(__file__).parent / "lerobot_venv" / "act_server.py"
REPO_ID = "grmg/export"  # LeRobot wants a repo id; with --dataset.root nothing is downloaded


class LeRobotServer:
    """The side-environment process that holds one LeRobot policy checkpoint."""

    def __init__(self, venv: Path, checkpoint: Path) -> None:
        env = side_env()
        cmd = [str(venv_python(venv)), str(SERVER), str(checkpoint)]
        self.process = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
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
    policy's action queue is cleared at every subtask, as our GR-MG agent clears its history."""

    name = "lerobot-act"

    def __init__(self, server: LeRobotServer) -> None:
        self.server = server
        self.instruction = ""

    def start_task(self, task: Task | None, instruction: str, env: TabletopEnv | None = None) -> None:
        self.instruction = instruction
        self.server.request({"cmd": "reset"})

    def act(self, obs: Observation) -> np.ndarray:
        static, wrist = obs.images["static"], obs.images["wrist"]
        header = {
            "cmd": "act",
            "size": list(static.shape[:2]),
            "state": obs.state_vector().astype(float).tolist(),
            "task": self.instruction,
        }
        answer = self.server.request(header, static.tobytes() + wrist.tobytes())
        return np.asarray(answer["action"], dtype=np.float64)


class LeRobotAgentFactory:
    """``make_agent(seed)`` for ``evaluate``: one server for every chain (ACT is deterministic at
    inference, so the seed changes nothing on its side)."""

    name = "lerobot-act"

    def __init__(self, server: LeRobotServer) -> None:
        self.server = server

    def __call__(self, seed: int) -> LeRobotAgent:
        return LeRobotAgent(self.server)


def side_env() -> dict[str, str]:
    """The side environment's process environment: offline, none of our PYTHONPATH."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", WANDB_MODE="disabled")
    return env


def train(venv: Path, dataset: Path, out: Path, args: argparse.Namespace) -> dict:
    """``lerobot-train`` until ``--steps`` or the budget; returns the checkpoint it left and timings."""
    cmd = [
        str(venv / "bin" / "lerobot-train"),
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={dataset}",
        "--dataset.use_imagenet_stats=false",
        "--policy.type=act",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.pretrained_backbone_weights=null",
        f"--policy.chunk_size={args.chunk}",
        f"--policy.n_action_steps={args.n_action_steps}",
        f"--output_dir={out}",
        f"--steps={args.steps}",
        f"--batch_size={args.batch_size}",
        f"--save_freq={args.save_every}",
        f"--log_freq={max(1, args.save_every // 10)}",
        "--eval_freq=0",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--seed={args.seed}",
        *args.lerobot_arg,
    ]
    env = side_env() | {"HF_LEROBOT_HOME": str(out.parent / "lerobot-home")}
    started = time.monotonic()
    process = subprocess.Popen(cmd, env=env, start_new_session=True)  # its own group: stopped whole
    stopped = False
    try:
        process.wait(timeout=args.budget_min * 60)
    except subprocess.TimeoutExpired:
        stopped = True
    finally:  # the budget, or this script interrupted: never leave a training behind
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
            process.wait(timeout=60)
    wall = time.monotonic() - started
    checkpoints = sorted((out / "checkpoints").glob("[0-9]*"), key=lambda p: int(p.name)) if out.exists() else []
    if not checkpoints:
        raise SystemExit(f"lerobot_act: lerobot-train left no checkpoint in {out} (exit status {process.returncode})")
    if not stopped and process.returncode != 0:
        raise SystemExit(f"lerobot_act: lerobot-train failed with exit status {process.returncode}")
    return {
        "train_wall_s": wall,
        "stopped_at_budget": stopped,
        "checkpoint_step": int(checkpoints[-1].name),
        "checkpoint": str(checkpoints[-1] / "pretrained_model"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, required=True, help="recordings folder with the demonstrations")
    parser.add_argument("--tasks", help="comma-separated tasks to train on (default: all in the folder)")
    parser.add_argument("--variants", default="A,B,C", help="scene variants to train on (default A,B,C)")
    parser.add_argument("--budget-min", type=float, default=48.0, help="training wall-clock budget (default 48)")
    parser.add_argument("--steps", type=int, default=100_000, help="training steps at most (default 100000)")
    parser.add_argument("--save-every", type=int, default=500, help="checkpoint every N steps (default 500)")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--chunk", type=int, default=20, help="ACT chunk_size (default 20)")
    parser.add_argument("--n-action-steps", type=int, default=10, help="actions executed per chunk (default 10)")
    parser.add_argument(
        "--lerobot-arg",
        action="append",
        default=[],
        metavar="--KEY=VALUE",
        help="one more lerobot-train option, e.g. --lerobot-arg=--policy.dim_model=256 (repeatable)",
    )
    parser.add_argument("--variant", default="D", help="evaluation variant (default D)")
    parser.add_argument("--chains", type=int, default=20, help="evaluation chains (default 20)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--work", type=Path, help="working folder (default: a new temporary one, kept)")
    parser.add_argument("--venv", type=Path, default=DEFAULT_VENV, help=f"side environment (default {DEFAULT_VENV})")
    add_out_option(parser, None)
    args = parser.parse_args()
    ensure_venv(args.venv, "0.4.4")
    work = args.work or Path(tempfile.mkdtemp(prefix="lerobot-act-"))
    dataset = work / "dataset"
    names = tuple(args.tasks.split(",")) if args.tasks else None
    export = export_lerobot(
        ExportConfig(args.data, dataset, annotations=("full",), tasks=names, variants=tuple(args.variants.split(",")))
    )
    print(f"exported {export.episodes} episodes, {export.frames} frames to {dataset}", file=sys.stderr)
    trained = train(args.venv, dataset, work / "train", args)
    image_size = json.loads((dataset / "meta/info.json").read_text())["features"]["observation.images.static"]["shape"][
        0
    ]
    server = LeRobotServer(args.venv, Path(trained["checkpoint"]))
    try:
        config = EnvConfig(variant=args.variant, image_size=image_size, render=True)
        report = evaluate(LeRobotAgentFactory(server), args.variant, args.chains, args.seed, env_config=config)
    finally:
        server.close()
    data = {
        "settings": {k: shown(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "export": {"episodes": export.episodes, "frames": export.frames, "tasks": export.tasks},
        "training": trained | {"checkpoint": shown(Path(trained["checkpoint"]))},
        "eval": report.to_json(),
    }
    md = (
        f"# LeRobot ACT (lerobot-train, from scratch, CPU) in our harness\n\n"
        f"Trained on {export.episodes} exported demonstrations ({export.frames} frames) for "
        f"{trained['train_wall_s'] / 60:.1f} min, checkpoint step {trained['checkpoint_step']}"
        f"{' (stopped at the budget)' if trained['stopped_at_budget'] else ''}; evaluated on variant "
        f"{args.variant}.\n\n```\n{report.table()}\n```\n"
    )
    save(args.out, md, data)


if __name__ == "__main__":
    main()
