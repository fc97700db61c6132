"""`grmg train ...`: the training commands, one module per model, registered here with one line each."""

from __future__ import annotations

import argparse

from grmg.commands import train_goalgen, train_policy


def register(sub: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """Add the `train` group to the top-level parser and return its sub-parsers for the models."""
    p = sub.add_parser(
        "train",
        help="train GR-MG's goal image generator or policy from a recordings folder",
        description="Train a GR-MG module. Checkpoints are folders (config.json, model.safetensors, train_state/); "
        "--resume continues an interrupted run exactly where its last checkpoint left off.",
    )
    models = p.add_subparsers(dest="train_command", metavar="MODEL", required=True)
    train_goalgen.register(models)
    train_policy.register(models)
    return models
