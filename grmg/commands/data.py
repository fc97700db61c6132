"""`grmg data ...`: the recordings-folder commands. Each action lives in its own module and adds its
subparser here with one line, so the group's `--help` lists them all."""

from __future__ import annotations

import argparse

from grmg.commands import data_folder, data_generate, data_lerobot, data_stats


def register(sub: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """Add the `data` group to the top-level parser and return its sub-parsers for the actions."""
    p = sub.add_parser(
        "data",
        help="list, summarise, verify, label, generate, import and export episodes in a recordings folder",
        description="Work with a folder of MCAP episodes (see recordings/README.md for the format).",
    )
    actions = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)
    data_folder.register(actions)
    data_stats.register(actions)
    data_generate.register(actions)
    data_lerobot.register(actions)
    return actions
