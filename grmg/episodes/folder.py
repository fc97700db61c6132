"""The recordings folder: what the `grmg data` commands and the workbench call.

A folder holds ``<id>.mcap`` episodes and, next to them, the traces of interrupted work:
``*.mcap.partial`` (a recorder was killed), ``*.mcap.relabel`` (a relabel was killed), ``quarantine/``
and ``trash/``. *Opening* the folder (``open_folder``, done by ``list_episodes`` unless told not to)
turns those traces back into a clean state -- recovering partials, removing dead relabel copies --
without ever deleting data. ``verify_folder`` only reads.

The operations on single episodes live in their own modules and are re-exported here, so callers
need one import: ``episode_path`` (layout), ``relabel``/``validate_label`` (relabel),
``trash``/``restore``/``list_trash`` (trash), ``EpisodeEntry`` (entries).
"""

from __future__ import annotations

from pathlib import Path

from tqdm import tqdm

from grmg.episodes.entries import EpisodeEntry, full_entry, summary_entry
from grmg.episodes.labels import validate_label
from grmg.episodes.layout import RELABEL_SUFFIX, TRASH, episode_files, episode_path, id_of, require_folder
from grmg.episodes.locks import claim
from grmg.episodes.recovery import recover_folder
from grmg.episodes.relabel import clean_relabel_leftovers, relabel
from grmg.episodes.trash import list_trash, restore, trash
from grmg.episodes.writer import EPISODE_SUFFIX, PARTIAL_SUFFIX

__all__ = [
    "TRASH",
    "EpisodeEntry",
    "episode_path",
    "list_episodes",
    "list_trash",
    "open_folder",
    "relabel",
    "restore",
    "trash",
    "validate_label",
    "verify_folder",
]


def open_folder(folder: str | Path) -> list[str]:
    """Recover every partial no live writer holds and clean up killed relabels; one line per file
    handled (empty when the folder was already clean)."""
    folder = require_folder(folder)
    notes = [result.reason for result in recover_folder(folder)]
    return notes + clean_relabel_leftovers(folder)


def list_episodes(folder: str | Path, recover: bool = True) -> list[EpisodeEntry]:
    """Every ``*.mcap`` in the folder, sorted by id, from the MCAP summaries only (cheap). Files that
    are not usable episodes are entries with ``error`` set; listing never raises because of a file.
    Episodes being recorded are not listed: they are ``*.mcap.partial`` until saved."""
    folder = require_folder(folder)
    if recover:
        open_folder(folder)
    return [summary_entry(path) for path in episode_files(folder)]


def verify_folder(folder: str | Path, progress: bool = False) -> list[EpisodeEntry]:
    """Read and decode every episode completely and say which are bad and why; modifies nothing.

    Also reported as bad: a ``*.mcap.partial`` no live writer holds and a leftover ``*.mcap.relabel``
    (interrupted work that opening the folder would resolve), since training would not see them.
    """
    folder = require_folder(folder)
    files = episode_files(folder)
    entries = [full_entry(path) for path in tqdm(files, desc="verify", unit="file", disable=not progress)]
    for suffix, what in (
        (PARTIAL_SUFFIX, "unfinished recording (a recorder was killed)"),
        (EPISODE_SUFFIX + RELABEL_SUFFIX, "copy left by an interrupted relabel"),
    ):
        for path in sorted(folder.glob("*" + suffix)):
            if not path.is_file():
                continue
            with claim(path) as held:
                if held is not None:
                    error = f"{what}; open the folder (grmg data list) to resolve it"
                    entries.append(EpisodeEntry(path, id_of(path, suffix), None, None, None, error))
    return sorted(entries, key=lambda e: (e.id, e.path.name))
