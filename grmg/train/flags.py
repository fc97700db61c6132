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


def add_config_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per TrainConfig field; a flag not given leaves the base config's value."""
    hints = typing.get_type_hints(TrainConfig)
    for f in dataclasses.fields(TrainConfig):
        flag, kind = "--" + f.name.replace("_", "-"), hints[f.name]
        common = {"default": argparse.SUPPRESS, "help": f"(default {f.default})"}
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
