"""Deleting an episode without losing it: ``trash`` moves ``<id>.mcap`` into ``<folder>/trash/``,
``restore`` moves it back. Nothing is ever overwritten.

A move is a hard link to the new name followed by removing the old one (both directories fsynced):
``os.link`` fails if the target exists, which a plain rename would silently replace. A process
killed between the two steps leaves the same file under both names; the next ``trash`` or
``restore`` of that id sees that they are one file and finishes the move.
"""

from __future__ import annotations

import os
from pathlib import Path

from grmg.episodes.entries import EpisodeEntry, summary_entry
from grmg.episodes.layout import TRASH, episode_files, episode_path, require_folder
from grmg.episodes.mcapio import durable_mkdir, fsync_dir


def trash(folder: str | Path, episode_id: str) -> Path:
    """Move an episode to the trash (what the workbench's Delete button does); returns its new path."""
    folder = require_folder(folder)
    src = episode_path(folder, episode_id)
    durable_mkdir(folder / TRASH)
    return _move(src, episode_path(folder / TRASH, episode_id), episode_id, "in the folder")


def restore(folder: str | Path, episode_id: str) -> Path:
    """Move a trashed episode back into the folder; returns its path there."""
    folder = require_folder(folder)
    src = episode_path(folder / TRASH, episode_id)
    return _move(src, episode_path(folder, episode_id), episode_id, "in the trash")


def list_trash(folder: str | Path) -> list[EpisodeEntry]:
    """The trashed episodes, sorted by id (an empty list when nothing was ever trashed)."""
    trash_dir = require_folder(folder) / TRASH
    return [summary_entry(p) for p in episode_files(trash_dir)] if trash_dir.is_dir() else []


def _move(src: Path, dst: Path, episode_id: str, where: str) -> Path:
    if not src.is_file():
        raise FileNotFoundError(f"{src}: no episode {episode_id!r} {where}")
    try:
        os.link(src, dst)
    except FileExistsError:
        if not os.path.samefile(src, dst):  # same file: an interrupted move, finished below
            raise FileExistsError(
                f"{dst} already exists; refusing to overwrite it with {src} (move one of them away first)"
            ) from None
    fsync_dir(dst.parent)
    os.unlink(src)
    fsync_dir(src.parent)
    return dst
