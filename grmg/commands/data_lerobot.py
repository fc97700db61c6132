"""`grmg data export | import --format lerobot`: LeRobotDataset v3.0 folders (grmg/interop/lerobot)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from grmg.interop.lerobot.layout import NO_TEXT_TASK

FORMATS = ("lerobot",)
USER_ERRORS = (ValueError, OSError)  # LeRobotFormatError and EpisodeError are ValueErrors

_EXPORT_DESCRIPTION = f"""\
Write the episodes of recordings folder DIR as a LeRobotDataset v3.0 folder OUT (codebase_version
v3.0, fps 10): meta/info.json, meta/stats.json, meta/tasks.parquet, meta/episodes/, data/ (one
parquet row per frame: action, observation.state, timestamp, frame_index, episode_index, index,
task_index) and one H.264 mp4 stream per camera (observation.images.static, .wrist), one video
frame per row. LeRobot's own LeRobotDataset(repo_id, root=OUT) loads it.

  episodes without text (no_text)      get the task string {NO_TEXT_TASK!r}
  episodes without actions (no_action) are left out, and counted in the summary
  an episode recorded at another rate  is left out, and counted
  OUT that exists                      is refused, unless --overwrite (only replaces a LeRobot dataset)
  --image-size PX                      resizes every frame to PX x PX (statistics describe the resized frames)

The folder is built beside OUT under a hidden name and renamed when complete.
"""

_IMPORT_DESCRIPTION = f"""\
Turn the episodes of LeRobotDataset v3.0 folder DIR into MCAP episodes in recordings folder OUT.

An episode becomes an arm episode (full, or no_text when its task is "" or {NO_TEXT_TASK!r}) when
the dataset has our 7-D action, our 15-D observation.state and observation.images.wrist, as our own
export has; otherwise a no_action video episode (the static camera: observation.images.static, else
the first video feature; black wrist frames), and one with no text either is left out. Frames are
centre-cropped and resized to --size like `grmg data import-video`. The whole folder is checked
before anything is written; a bad one is a one-line error naming the file and field.
"""


def _names(text: str | None) -> tuple[str, ...] | None:
    return None if text is None else tuple(part.strip() for part in text.split(",") if part.strip())


def _left_out(counts) -> str:
    return ", ".join(f"{n} {why}" for why, n in sorted(counts.items())) or "none"


def _cmd_export(args: argparse.Namespace) -> int:
    from grmg.episodes.schema import ANNOTATIONS
    from grmg.interop.lerobot import ExportConfig, export_lerobot

    annotations = _names(args.annotation) or ANNOTATIONS
    unknown = [a for a in annotations if a not in ANNOTATIONS]
    if unknown:
        raise SystemExit(f"grmg data export: unknown annotation {unknown[0]!r}; choose from {', '.join(ANNOTATIONS)}")
    try:
        config = ExportConfig(
            source=Path(args.dir),
            out=Path(args.out),
            annotations=annotations,
            tasks=_names(args.tasks),
            variants=_names(args.variants),
            overwrite=args.overwrite,
            image_size=args.image_size,
        )
        report = export_lerobot(config, progress=not args.quiet)
    except USER_ERRORS as e:
        raise SystemExit(f"grmg data export: {e}") from None
    for bad in report.bad_files:
        print(f"skipped a file that is not an episode: {bad}", file=sys.stderr)
    print(
        f"wrote {report.episodes} episodes, {report.frames} frames, {report.tasks} tasks to {report.out} "
        f"in {report.wall_s:.1f} s (LeRobotDataset v3.0)"
    )
    for cam, (height, width) in report.image_sizes.items():
        source = report.source_sizes[cam]
        if source != (height, width):
            print(f"{cam} camera: resized from {source[1]}x{source[0]} to {width}x{height}")
    print(f"left out: {_left_out(report.left_out)}")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from grmg.interop.lerobot import ImportConfig, import_lerobot

    config = ImportConfig(source=Path(args.dir), out=Path(args.out), image_size=args.size)
    try:
        report = import_lerobot(config, progress=not args.quiet)
    except USER_ERRORS as e:
        raise SystemExit(f"grmg data import: {e}") from None
    counts = ", ".join(f"{n} {a}" for a, n in sorted(report.annotations.items())) or "none"
    print(f"wrote {len(report.paths)} episodes ({counts}) to {config.out} in {report.wall_s:.1f} s")
    print(f"episodes became {report.kind} episodes: {report.why}")
    print(f"left out: {_left_out(report.left_out)}")
    for note, n in sorted(report.notes.items()):
        print(f"note: {n} episodes {note}")
    return 0


def register(data_sub: argparse._SubParsersAction) -> None:
    """Add `export` and `import` to the `grmg data` group (called once from grmg/commands/data.py)."""
    p = data_sub.add_parser(
        "export",
        help="write episodes as a LeRobotDataset v3.0 folder",
        description=_EXPORT_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("dir", help="recordings folder")
    p.add_argument("--format", required=True, choices=FORMATS, help="the dataset format to write")
    p.add_argument("--out", required=True, metavar="OUT", help="dataset folder to create")
    p.add_argument("--annotation", metavar="A,B", help="annotations to export (default: all; no_action is left out)")
    p.add_argument("--tasks", metavar="A,B,...", help="benchmark tasks to export (default: all, and episodes without)")
    p.add_argument("--variants", metavar="A,B,C", help="scene variants to export (default: all)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it is a LeRobot dataset")
    p.add_argument(
        "--image-size",
        type=int,
        metavar="PX",
        help="resize every camera frame to PX x PX (area averaging, as the policy's data loader does; "
        "even; default: the recorded size)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_export)

    p = data_sub.add_parser(
        "import",
        help="turn a LeRobotDataset v3.0 folder into MCAP episodes",
        description=_IMPORT_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("dir", help="LeRobot dataset folder (the one holding meta/info.json)")
    p.add_argument("--format", required=True, choices=FORMATS, help="the dataset format to read")
    p.add_argument("--out", required=True, metavar="RECORDINGS", help="recordings folder to write into")
    p.add_argument("--size", type=int, default=128, help="camera image size in pixels (default 128)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_import)
