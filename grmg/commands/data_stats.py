"""`grmg data stats DIR`: how much of what a recordings folder holds, the summary LeRobot users expect.

Episodes, frames and duration per task, annotation, variant, embodiment and source, from the MCAP
summaries only (as ``grmg data list``, so hours of recordings are counted in a moment). Bad files are
counted apart and never in the totals: they are not training data.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass

from grmg.commands.data_folder import open_and_list
from grmg.commands.terminal import printable

FIELDS = ("task", "annotation", "variant", "embodiment", "source")
NONE = "—"  # an empty task or variant (play, imported videos)


@dataclass
class Tally:
    episodes: int = 0
    frames: int = 0
    duration_s: float = 0.0

    def add(self, entry) -> None:
        self.episodes += 1
        self.frames += entry.frames
        self.duration_s += entry.duration_s


def folder_stats(entries: list) -> dict:
    """The totals and the per-field tallies of the good entries, plus how many entries were bad."""
    total, by = Tally(), {field: {} for field in FIELDS}
    good = [e for e in entries if e.ok]
    for entry in good:
        total.add(entry)
        for field in FIELDS:
            by[field].setdefault(getattr(entry.meta, field) or NONE, Tally()).add(entry)
    return {
        **vars(total),
        "bad": len(entries) - len(good),
        "by": {field: {k: vars(v) for k, v in sorted(tallies.items())} for field, tallies in by.items()},
    }


def _minutes(seconds: float) -> str:
    return f"{seconds:.1f} s ({seconds / 60:.1f} min)"


def _print_stats(stats: dict) -> None:
    n = stats["bad"]
    bad = f"; {n} bad file{'s' if n != 1 else ''} not counted (grmg data list names them)" if n else ""
    print(f"{stats['episodes']} episodes, {stats['frames']} frames, {_minutes(stats['duration_s'])}{bad}")
    for field, rows in stats["by"].items():
        width = max([len(field), *(len(printable(k)) for k in rows)])
        print(f"\n{field:{width}s}  {'episodes':>8s}  {'frames':>8s}  {'duration':>10s}")
        for key, row in rows.items():
            duration = f"{row['duration_s']:.1f} s"
            print(f"{printable(key):{width}s}  {row['episodes']:8d}  {row['frames']:8d}  {duration:>10s}")


def _cmd_stats(args: argparse.Namespace) -> int:
    stats = folder_stats(open_and_list(args.dir, "stats"))
    if args.json:
        print(json.dumps(stats, indent=1, ensure_ascii=False))
    else:
        _print_stats(stats)
    return 0


def register(data_sub: argparse._SubParsersAction) -> None:
    """Add `stats` to the `grmg data` group (called once from grmg/commands/data.py)."""
    p = data_sub.add_parser(
        "stats",
        help="episodes, frames and duration per task, annotation, variant, embodiment and source",
        description="Summarise a recordings folder: the total episodes, frames and duration, then the same per "
        "task, annotation, variant, embodiment and source. Read from the MCAP summaries (fast); bad files are "
        "counted apart. Like `grmg data list`, opening the folder first recovers partials left by killed recorders.",
    )
    p.add_argument("dir", help="recordings folder")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_stats)
