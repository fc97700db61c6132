"""Where things live in a recordings folder, and the one function that turns an id into a path.

Ids arrive from the command line and from the browser, so every path an operation touches is built
here and checked: an id is a single file name (``schema.validate_id``), and the file it names must
resolve to a direct child of the folder, so a symlink cannot smuggle a relabel, trash or restore to
a file outside it.
"""

from __future__ import annotations

from pathlib import Path

from grmg.episodes.schema import validate_id
from grmg.episodes.writer import EPISODE_SUFFIX

TRASH = "trash"  # trashed episodes, restorable; never read as training data
RELABEL_SUFFIX = ".relabel"  # <id>.mcap.relabel: the copy a relabel writes before renaming it over <id>.mcap


def episode_path(folder: str | Path, episode_id: str) -> Path:
    """``<folder>/<id>.mcap`` for a valid id; ValueError naming the id for anything that would leave
    the folder (``../x``, ``/etc/passwd``, ``a/b``, a symlink pointing elsewhere)."""
    validate_id(episode_id)  # its error names the id
    folder = Path(folder)
    path = folder / f"{episode_id}{EPISODE_SUFFIX}"
    root = folder.resolve()
    target = path.resolve()
    if target.parent != root:
        raise ValueError(f"episode id {episode_id!r}: {path} resolves to {target}, which is outside {root}")
    return path


def episode_files(folder: Path) -> list[Path]:
    """Every ``*.mcap`` directly in the folder, sorted by id (partials, relabel copies, trash and
    quarantine never match)."""
    return sorted(folder.glob("*" + EPISODE_SUFFIX), key=lambda p: p.name)


def id_of(path: Path, suffix: str = EPISODE_SUFFIX) -> str:
    """The id a file name stands for: ``<id><suffix>``."""
    return path.name[: -len(suffix)] if path.name.endswith(suffix) else path.name


def require_folder(folder: str | Path) -> Path:
    folder = Path(folder)
    if not folder.is_dir():
        raise NotADirectoryError(f"{folder}: not a folder (no such recordings folder)")
    return folder
