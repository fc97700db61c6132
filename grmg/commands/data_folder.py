"""`grmg data list | verify | label | trash | restore | import-video`: the recordings-folder actions.

User errors (a bad id, a label that is too long, a file that does not decode, a missing folder) end
with a one-line message naming the file, id or value and exit status 1 or 2, never a traceback.
Names and texts read from the folder are printed through ``terminal.printable``, so a file name with
an escape sequence or a tab cannot reach the terminal or break the columns.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from dataclasses import asdict
from pathlib import Path

from grmg.commands.terminal import printable
from grmg.signals import sigterm_as_interrupt

ANNOTATION_ORDER = ("full", "no_text", "no_action")
INSTRUCTION_WIDTH = 48
USER_ERRORS = (ValueError, OSError)  # EpisodeError is a ValueError; missing files and folders are OSErrors


def _fail(action: str, error: Exception) -> SystemExit:
    return SystemExit(f"grmg data {action}: {error}")


def _entry_json(entry) -> dict:
    return {
        "id": entry.id,
        "path": str(entry.path),
        "frames": entry.frames,
        "duration_s": entry.duration_s,
        "error": entry.error,
        "meta": asdict(entry.meta) if entry.meta is not None else None,
    }


def _yes_no(value: bool | None) -> str:
    return "?" if value is None else ("yes" if value else "no")


def _entry_line(entry, id_width: int) -> str:
    m = entry.meta
    entry_id = printable(entry.id)
    if m is None:
        return f"{entry_id:{id_width}s}  BAD: {printable(entry.error)}"
    text = printable(m.instruction) or "—"
    if len(text) > INSTRUCTION_WIDTH:
        text = text[: INSTRUCTION_WIDTH - 1] + "…"
    frames = "?" if entry.frames is None else str(entry.frames)
    duration = "?" if entry.duration_s is None else f"{entry.duration_s:.1f}s"
    line = (
        f"{entry_id:{id_width}s}  {m.annotation:9s}  {text:{INSTRUCTION_WIDTH}s}  {frames:>5s} frames  {duration:>7s}  "
        f"variant {printable(m.variant) or '—'}  {m.embodiment:5s}  {m.source:6s}  success {_yes_no(m.success):3s}  "
        f"recovered {_yes_no(m.recovered)}"
    )
    return f"{line}  BAD: {printable(entry.error)}" if entry.error else line


def _footer(entries: list) -> str:
    good = [e for e in entries if e.ok]
    counts = Counter(e.meta.annotation for e in good)
    parts = [f"{counts.get(a, 0)} {a}" for a in ANNOTATION_ORDER]
    bad = len(entries) - len(good)
    return f"{len(good)} episodes ({', '.join(parts)}); {bad} bad"


def _print_entries(entries: list, as_json: bool) -> None:
    if as_json:
        print(json.dumps([_entry_json(e) for e in entries], indent=1, ensure_ascii=False))
        return
    id_width = max((len(printable(e.id)) for e in entries), default=0)
    for entry in entries:
        print(_entry_line(entry, id_width))
    print(_footer(entries))


def open_and_list(folder: str, action: str) -> list:
    """Open the folder (its notes on stderr: partials recovered, leftovers removed) and list it."""
    from grmg.episodes.folder import list_episodes, open_folder

    try:
        for note in open_folder(folder):
            print(printable(note), file=sys.stderr)
        return list_episodes(folder, recover=False)
    except USER_ERRORS as e:
        raise _fail(action, e) from None


def _cmd_list(args: argparse.Namespace) -> int:
    from grmg.episodes.folder import list_trash

    if args.trash:
        try:
            entries = list_trash(args.dir)
        except USER_ERRORS as e:
            raise _fail("list", e) from None
    else:
        entries = open_and_list(args.dir, "list")
    _print_entries(entries, args.json)
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from grmg.episodes.folder import verify_folder

    try:
        entries = verify_folder(args.dir, progress=not (args.json or args.quiet))
    except USER_ERRORS as e:
        raise _fail("verify", e) from None
    if args.json:
        _print_entries(entries, as_json=True)
    else:
        for entry in entries:
            name = printable(entry.path.name)
            print(f"BAD  {name}: {printable(entry.error)}" if entry.error else f"ok   {name}")
        print(_footer(entries))
    return 1 if any(e.error for e in entries) else 0


def _cmd_label(args: argparse.Namespace) -> int:
    from grmg.episodes.folder import relabel

    if args.clear == (args.text is not None):
        raise SystemExit("grmg data label: give either a label text or --clear (not both, not neither)")
    try:
        meta = relabel(args.dir, args.id, None if args.clear else args.text)
    except USER_ERRORS as e:
        raise _fail("label", e) from None
    print(f"{meta.id}: annotation {meta.annotation}, instruction {meta.instruction or '—'!r}")
    return 0


def _cmd_trash(args: argparse.Namespace) -> int:
    from grmg.episodes.folder import restore, trash

    move = trash if args.data_command == "trash" else restore
    try:
        path = move(args.dir, args.id)
    except USER_ERRORS as e:
        raise _fail(args.data_command, e) from None
    print(f"{args.id}: moved to {path}")
    return 0


def _cmd_import_video(args: argparse.Namespace) -> int:
    from grmg.episodes.video import import_video

    sigterm_as_interrupt()  # a stopped import discards its half-written episode, as Ctrl+C does
    try:
        path = import_video(
            Path(args.file),
            args.text,
            Path(args.out),
            image_size=args.size,
            fps=args.fps,
            max_hz=args.max_hz,
            task=args.task,
            variant=args.variant,
            progress=not args.quiet,
        )
    except USER_ERRORS as e:
        raise _fail("import-video", e) from None
    print(f"wrote {path}")
    return 0


def register(data_sub: argparse._SubParsersAction) -> None:
    """Add the folder actions to the `grmg data` group (called once from grmg/commands/data.py)."""
    p = data_sub.add_parser(
        "list",
        help="one line per episode, bad files with their error",
        description="List the episodes of a folder from their MCAP summaries (fast). Opening the folder first "
        "recovers partials left by killed recorders and removes copies left by killed relabels.",
    )
    p.add_argument("dir", help="recordings folder")
    p.add_argument("--json", action="store_true", help="machine-readable output (every metadata field)")
    p.add_argument("--trash", action="store_true", help="list the trashed episodes instead")
    p.set_defaults(func=_cmd_list)

    p = data_sub.add_parser(
        "verify",
        help="read every episode completely; exit 1 if any is bad",
        description="Read and decode every message of every episode and name each bad file and why "
        "(truncated, not MCAP, wrong schema version, missing channel, frame count mismatch). Modifies nothing.",
    )
    p.add_argument("dir", help="recordings folder")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_verify)

    p = data_sub.add_parser(
        "label",
        help="set or clear an episode's instruction (hindsight labelling)",
        description="Set the instruction of an episode (annotation becomes full, or stays no_action) or clear "
        "it with --clear (full becomes no_text). Atomic: the file is rewritten to a copy and renamed over it, "
        "every frame byte-identical. Labels: 1-500 characters after trimming, no control characters.",
    )
    p.add_argument("dir", help="recordings folder")
    p.add_argument("id", help="episode id (the file name without .mcap)")
    p.add_argument("text", nargs="?", help="the new instruction")
    p.add_argument("--clear", action="store_true", help="remove the instruction instead")
    p.set_defaults(func=_cmd_label)

    moves = (("trash", "move an episode to DIR/trash/ (restorable)"), ("restore", "move a trashed episode back"))
    for name, what in moves:
        p = data_sub.add_parser(name, help=what, description=f"{what[0].upper()}{what[1:]}. Never overwrites a file.")
        p.add_argument("dir", help="recordings folder")
        p.add_argument("id", help="episode id")
        p.set_defaults(func=_cmd_trash)

    p = data_sub.add_parser(
        "import-video",
        help="turn a video or a folder of images into a text-labelled no_action episode",
        description="Decode an mp4/webm/avi file (OpenCV) or a folder of png/jpg images (in name order), "
        "centre-crop every frame to a square, resize it, and write it as a no_action episode with embodiment "
        "video. The wrist camera channel holds black frames (see recordings/README.md).",
    )
    p.add_argument("file", help="video file or image folder")
    p.add_argument("--text", required=True, help="the instruction (1-500 characters)")
    p.add_argument("--out", required=True, help="recordings folder to write to")
    p.add_argument("--size", type=int, default=128, help="output image size in pixels (default 128)")
    p.add_argument("--fps", type=float, help="frame rate to store (default: the video's own; 10 for images)")
    p.add_argument("--max-hz", type=float, help="subsample a faster source down to this rate")
    p.add_argument("--task", default="", help="benchmark task name, if the video shows one")
    p.add_argument("--variant", default="", help="scene variant, if any")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_import_video)
