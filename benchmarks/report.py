"""What every benchmark script shares: its `--out` and `--quick` options and writing its result
(a Markdown table printed and saved next to the raw numbers as JSON), so that `run_all.py` can run
any of them the same way and read their figures back."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def add_out_option(parser: argparse.ArgumentParser, default: Path | None) -> None:
    """``--out STEM``: where OUT.json (and OUT.md) go. ``default`` None means print only."""
    where = f"default {default.relative_to(RESULTS.parent)}" if default else "default: print only"
    parser.add_argument("--out", type=Path, default=default, help=f"write OUT.md and OUT.json ({where})")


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


def settings(args: argparse.Namespace) -> dict[str, object]:
    """The options a result was measured with, JSON-ready (paths as strings)."""
    return {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}


def markdown_table(title: str, headers: list[str], rows: list[list[str]]) -> str:
    lines = [f"# {title}\n", "| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def save(out: Path | None, md: str, data: dict) -> None:
    """Print the table and, unless ``out`` is None, write OUT.md and OUT.json."""
    print(md)
    if out is None:
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(md)
    out.with_suffix(".json").write_text(json.dumps(data, indent=1))
