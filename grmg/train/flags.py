"""Command-line flags for every TrainConfig field, shared by `grmg train ...` and grmg.train.launch.

Torch-free on purpose: `grmg --help` builds every subcommand's parser, and importing torch for that
would add seconds to every command.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing

from grmg.train.config import TrainConfig


def _optional_float(text: str) -> float | None:
    return None if text.lower() == "none" else float(text)


# What the less obvious fields mean, in the help text; every other field's help is its default.
_HELP = {
    "steps": "optimiser steps",
    "batch_size": "global batch size (split across DDP ranks)",
    "lr": "peak learning rate (AdamW, warmup then cosine)",
    "warmup_steps": "linear warmup steps",
    "seed": "seed of initialisation, data order and noise",
    "device": "auto (cuda when present), cpu or cuda[:N]",
    "num_workers": "DataLoader worker processes",
    "precision": "fp32 or bf16 (autocast)",
    "log_every": "steps between log lines",
    "ckpt_every": "steps between checkpoints",
}


def add_config_flags(parser: argparse.ArgumentParser, presets: bool = False) -> None:
    """One flag per TrainConfig field; a flag not given leaves the base config's value. With `presets`
    the base is the model's preset for its --config, and the help says so."""
    hints = typing.get_type_hints(TrainConfig)
    for f in dataclasses.fields(TrainConfig):
        flag, kind = "--" + f.name.replace("_", "-"), hints[f.name]
        default = "default: per --config" if presets else f"default {f.default}"
        what = f"{_HELP[f.name]} " if f.name in _HELP else ""
        common = {"default": argparse.SUPPRESS, "help": f"{what}({default})"}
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
