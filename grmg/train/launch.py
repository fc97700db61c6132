"""Generic entry point: train any `TrainTask` by import path, alone or under torchrun.

    python -m grmg.train.launch grmg.train.toy:ToyRegression --out runs/toy --steps 200
    torchrun --nproc_per_node 2 -m grmg.train.launch grmg.train.toy:ToyRegression --out runs/toy --steps 200
    python -m grmg.train.launch grmg.train.toy:ToyRegression --out runs/toy --steps 400 --resume

The task is `module:callable`, called with the keyword arguments of `--task-kwargs` (a JSON object)
and returning a TrainTask. Every TrainConfig field is a flag (`--batch-size`, `--lr`, `--grad-clip
none`, ...). Model-specific commands (`grmg train goalgen`) call `Trainer` directly and work under
torchrun the same way: the trainer reads torchrun's environment itself.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from grmg.train.flags import add_config_flags, config_from_args
from grmg.train.task import TrainTask


def load_task(spec: str, kwargs: dict) -> TrainTask:
    module_name, _, attr = spec.partition(":")
    if not attr:
        raise SystemExit(f"task {spec!r}: expected module:callable, e.g. grmg.train.toy:ToyRegression")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as e:
        raise SystemExit(f"task {spec!r}: {e}") from None
    task = factory(**kwargs)
    if not isinstance(task, TrainTask):
        raise SystemExit(f"task {spec!r} returned a {type(task).__name__}, not a TrainTask")
    return task


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m grmg.train.launch",
        description="Train a TrainTask with the shared loop (AdamW, warmup+cosine, EMA, atomic checkpoints, "
        "exact resume, DDP under torchrun).",
    )
    parser.add_argument("task", help="module:callable returning a TrainTask, e.g. grmg.train.toy:ToyRegression")
    parser.add_argument("--out", required=True, help="run folder: log.jsonl, checkpoints/step_*/, samples/")
    parser.add_argument("--resume", action="store_true", help="continue from the run folder's newest checkpoint")
    parser.add_argument("--task-kwargs", default="{}", help="JSON object of keyword arguments for the task")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_config_flags(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    from grmg.train.stop import TrainingStopped
    from grmg.train.trainer import Trainer

    args = build_parser().parse_args(argv)
    try:
        kwargs = json.loads(args.task_kwargs)
    except json.JSONDecodeError as e:
        raise SystemExit(f"--task-kwargs is not JSON: {e}") from None
    if not isinstance(kwargs, dict):
        raise SystemExit(f"--task-kwargs must be a JSON object, got {args.task_kwargs!r}")
    task = load_task(args.task, kwargs)
    try:
        config = config_from_args(args)
    except (TypeError, ValueError) as e:
        raise SystemExit(f"bad training setting: {e}") from None
    try:
        result = Trainer(task, config, args.out, progress=not args.quiet).fit(resume=args.resume)
    except TrainingStopped as e:
        print(f"{e}; --resume continues from it", file=sys.stderr)
        return e.exit_code
    if result.rank == 0:
        print(f"trained {task.name} to step {result.step}; checkpoint {result.checkpoint}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
