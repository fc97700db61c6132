"""What every benchmark script shares: its `--out` and `--quick` options, writing its result (a
Markdown table printed and saved next to the raw numbers as JSON), so that `run_all.py` can run any
of them the same way and read their figures back, and the paths a result may record: never a
machine's layout, so a committed result reads the same on every clone.

The scripts live in speed/, studies/ and release/ and put this folder on ``sys.path`` to import it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
CHECKOUT = Path(__file__).resolve().parents[1]


def add_out_option(parser: argparse.ArgumentParser, default: Path | None) -> None:
    """``--out STEM``: where OUT.json (and OUT.md) go. ``default`` None means print only."""
    where = f"default {default.relative_to(RESULTS.parent)}" if default else "default: print only"
    parser.add_argument("--out", type=Path, default=default, help=f"write OUT.md and OUT.json ({where})")


def add_policy_options(parser: argparse.ArgumentParser) -> None:
    """``--policy NAME=POLICY`` (repeatable) and ``--runs``: the policies a study compares by name."""
    parser.add_argument("--policy", action="append", required=True, help="NAME=POLICY: default or a run under --runs")
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="folder of the policies' run folders")


def named_policies(args: argparse.Namespace) -> list[tuple[str, str]]:
    """(name, path) per ``--policy``: ``default`` (the shipped checkpoint) as is, a run by name under ``--runs``."""
    pairs = [spec.partition("=")[::2] for spec in args.policy]
    return [(name, policy if policy == "default" else str(args.runs / policy)) for name, policy in pairs]


def parse_args(parser: argparse.ArgumentParser, quick: dict[str, object] | None = None) -> argparse.Namespace:
    """Parse, with ``--quick`` swapping the size defaults for ``quick``'s (options given explicitly
    still win). Quick runs time the same thing over fewer repetitions: run_all.py uses them to keep
    the whole report to about a quarter of an hour on two cores."""
    if quick:
        sizes = ", ".join(f"--{k.replace('_', '-')} {v}" for k, v in quick.items())
        parser.add_argument("--quick", action="store_true", help=f"a shorter run of the same measurement: {sizes}")
        known, _ = parser.parse_known_args()
        if known.quick:
            parser.set_defaults(**quick)
    return parser.parse_args()


def shown(path: str | Path) -> str:
    """A path as a result records it: a relative path as given; an absolute one relative to the
    checkout when inside it, as ``~/...`` under the home folder, else by its name alone."""
    path = Path(path)
    if not path.is_absolute():
        return path.as_posix()
    for base, prefix in ((CHECKOUT, ""), (Path.home(), "~/")):
        if path.is_relative_to(base):
            return prefix + path.relative_to(base).as_posix()
    return path.name


def portable(data: object, *folders: str | Path) -> object:
    """``data`` (JSON-like: dicts, lists, strings) with every string that is one of ``folders``, the
    checkout or a path inside one rewritten from that folder's ``shown`` name: a run's checkpoints
    under a work folder outside the checkout become ``<work folder's name>/runs/...``, a file of the
    checkout its path in the checkout."""
    return moved(data, {str(f): shown(f) for f in [*(Path(f).absolute() for f in folders), CHECKOUT]})


def moved(data: object, moves: dict[str, str]) -> object:
    """``data`` (JSON-like) with every string that is a folder of ``moves`` or a path inside one
    rewritten into that folder's new name (``.``: relative to it); the first folder that matches wins."""
    if isinstance(data, dict):
        return {k: moved(v, moves) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [moved(v, moves) for v in data]
    if not isinstance(data, str):
        return data
    for old, new in moves.items():
        if data == old:
            return new
        if data.startswith(old + "/"):
            rest = data[len(old) + 1 :]
            return rest if new == "." else f"{new}/{rest}"
    return data


def without_workers(words: list[str]) -> list[str]:
    """A command's words less its ``--workers N``: how many processes run an evaluation does not
    change its report, so two commands that differ only there are the same evaluation."""
    i = words.index("--workers") if "--workers" in words else len(words)
    return words[:i] + words[i + 2 :]


def settings(args: argparse.Namespace) -> dict[str, object]:
    """The options a result was measured with, JSON-ready: paths as ``shown`` strings (a checkpoint
    named like ``default`` stays as it is)."""
    return {k: shown(v) if isinstance(v, Path) or (isinstance(v, str) and v.startswith("/")) else v
            for k, v in vars(args).items()}  # fmt: skip


def markdown_table(title: str, headers: list[str], rows: list[list[str]]) -> str:
    lines = [f"# {title}\n", "| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def save(out: Path | None, md: str, data: dict, folders: tuple[str | Path, ...] = ()) -> None:
    """Print the table and, unless ``out`` is None, write OUT.md and OUT.json, the JSON's paths inside
    ``folders`` made ``portable``."""
    print(md)
    if out is None:
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(md)
    out.with_suffix(".json").write_text(json.dumps(portable(data, *folders), indent=1))
