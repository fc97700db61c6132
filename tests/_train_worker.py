"""The subprocess half of tests/test_train.py and tests/test_policy_ddp.py: a toy training run that
SIGKILLs itself mid-step, or a toy or tiny-policy run as one rank under torchrun that saves the
weights it ends with; and the task that signals itself mid-step (SIGKILL here, SIGINT or SIGTERM in
the tests' own process), and a launched toy run that is still training whenever a test signals it."""

from __future__ import annotations

import argparse
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path

from safetensors.torch import save_file

from grmg.train import TrainConfig, Trainer, TrainTask
from grmg.train.toy import ToyRegression

ENDLESS_STEPS = 10_000_000
# `python -m grmg.train.launch` arguments (then --out RUN) for a toy run far from done that logs every
# step and checkpoints only when it is stopped
ENDLESS_TOY = ["grmg.train.toy:ToyRegression", "--quiet", "--steps", str(ENDLESS_STEPS), "--log-every", "1"]
ENDLESS_TOY += ["--ckpt-every", str(ENDLESS_STEPS // 10), "--batch-size", "4"]


def wait_until_logged(run: Path, running: Callable[[], bool] = lambda: True) -> None:
    """Until the run in folder ``run`` has logged a step (its loop is running), or ``running()`` is False."""
    log = run / "log.jsonl"
    while running() and not (log.is_file() and log.read_text().count("\n")):
        time.sleep(0.05)


def toy_config(**overrides) -> TrainConfig:
    settings = {
        "steps": 20,
        "batch_size": 8,
        "lr": 1e-2,
        "warmup_steps": 4,
        "log_every": 1,
        "ckpt_every": 5,
        "seed": 7,
        "device": "cpu",
    }
    return TrainConfig(**(settings | overrides))


class SignalledMidStep(ToyRegression):
    """Sends itself ``signals`` inside the loss of step ``at`` (1-based): SIGKILL as a crash or an OOM
    kill does, SIGINT as Ctrl+C does, SIGTERM as a supervisor stopping it does."""

    def __init__(self, at: int, *signals: int, **kwargs):
        super().__init__(**kwargs)
        self.at, self.signals, self.calls = at, signals, 0

    def loss(self, model, batch):
        self.calls += 1
        if self.calls == self.at:
            for signum in self.signals:
                os.kill(os.getpid(), signum)
        return super().loss(model, batch)


def policy_run(data: Path, steps: int) -> tuple[TrainTask, TrainConfig]:
    """The tiny policy's pretrain stage with the loop settings the DDP test compares."""
    from grmg.policy import get_config
    from grmg.policy.train_task import PolicyTask

    return PolicyTask(data, get_config("tiny")), toy_config(steps=steps, lr=1e-3, ckpt_every=steps)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--ckpt-every", type=int, default=5)
    parser.add_argument("--kill-at", type=int, default=0)
    parser.add_argument("--dropout", type=float, default=0.1)
    parser.add_argument("--weights-dir")
    parser.add_argument("--policy-data", help="train the tiny policy (pretrain stage) on this recordings folder")
    args = parser.parse_args()
    if args.policy_data:
        task, config = policy_run(Path(args.policy_data), args.steps)
    elif args.kill_at:
        task = SignalledMidStep(args.kill_at, signal.SIGKILL, dropout=args.dropout)
        config = toy_config(steps=args.steps, ckpt_every=args.ckpt_every)
    else:
        task = ToyRegression(dropout=args.dropout)
        config = toy_config(steps=args.steps, ckpt_every=args.ckpt_every)
    result = Trainer(task, config, args.out, progress=False).fit()
    if args.weights_dir:
        weights = {f"raw.{k}": v for k, v in result.model.state_dict().items()}
        weights |= {f"ema.{k}": v for k, v in result.ema_model.state_dict().items()}
        save_file(weights, str(Path(args.weights_dir) / f"rank{result.rank}.safetensors"))


if __name__ == "__main__":
    main()
