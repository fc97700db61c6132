"""Command-line flags for every TrainConfig field, shared by `grmg train ...` and grmg.train.launch.

Torch-free on purpose: `grmg --help` builds every subcommand's parser, and importing torch for that
would add seconds to every command.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing

from grmg.train.config import TrainConfig

# What each TrainConfig field does, as `--help` says it (every field needs one: a test checks).
FLAG_HELP = {
    "steps": "optimiser steps",
    "batch_size": "global batch size (split across DDP ranks)",
    "lr": "peak learning rate (AdamW, linear warmup then cosine decay)",
    "weight_decay": "AdamW decoupled weight decay, on weight matrices only",
    "betas": "AdamW's moment decay rates",
    "warmup_steps": "linear warmup steps up to --lr",
    "min_lr_ratio": "the cosine decay ends at lr x this",
    "grad_clip": "max global gradient L2 norm; none disables clipping",
    "ema_decay": "decay of the exponential moving average of the weights that checkpoints hold",
    "ema_warmup": "ramp the EMA decay up over the first updates, as diffusers does",
    "log_every": "steps between log lines",
    "ckpt_every": "steps between checkpoints",
    "sample_every": "steps between sample grids of held-out examples (0: never)",
    "keep_checkpoints": "how many of the newest checkpoints to keep",
    "seed": "seed of initialisation, data order and noise",
    "num_workers": "DataLoader worker processes",
    "device": "auto (cuda when present), cpu or cuda[:N]",
    "precision": "fp32 or bf16 (autocast on the forward pass and the loss)",
}

RESUME_HELP = "continue from the run folder's newest intact checkpoint (damaged ones are skipped with a warning)"
INIT_HELP = "start from this checkpoint's (or run's) weights (\"default\": the shipped one)"


def _optional_float(text: str) -> float | None:
    return None if text.lower() == "none" else float(text)


def add_config_flags(parser: argparse.ArgumentParser, presets: bool = False) -> None:
    """One flag per TrainConfig field; a flag not given leaves the base config's value. With `presets`
    the base is the model's preset for its --config, and the help says so."""
    hints = typing.get_type_hints(TrainConfig)
    for f in dataclasses.fields(TrainConfig):
        flag, kind = "--" + f.name.replace("_", "-"), hints[f.name]
        default = "default: per --config" if presets else f"default {f.default}"
        common = {"default": argparse.SUPPRESS, "help": f"{FLAG_HELP[f.name]} ({default})"}
        if kind is bool:
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, **common)
        elif f.name == "betas":
            parser.add_argument(flag, type=float, nargs=2, metavar=("B1", "B2"), **common)
        elif f.name == "grad_clip":
            parser.add_argument(flag, type=_optional_float, metavar="NORM|none", **common)
        else:
            parser.add_argument(flag, type=kind, **common)


def config_from_args(args: argparse.Namespace, base: TrainConfig | None = None) -> TrainConfig:
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    return dataclasses.replace(base or TrainConfig(), **{k: v for k, v in vars(args).items() if k in names})
