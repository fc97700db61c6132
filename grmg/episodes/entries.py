"""One line of a folder listing: an episode file and what is known about it, or why it is unusable.

Two ways to fill it: ``summary_entry`` reads only the MCAP summary (metadata and message statistics,
no message data), which is what ``list`` needs for a folder of hours of recordings; ``full_entry``
reads and decodes every message with ``check_episode``, which is what ``verify`` promises. Both turn
every problem with the file into ``error`` instead of raising, so one bad file never hides the rest.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from grmg.episodes.channels import TOPIC_CAMERA, required_topics
from grmg.episodes.errors import EpisodeError
from grmg.episodes.layout import id_of
from grmg.episodes.reader import check_episode, read_meta, read_summary
from grmg.episodes.schema import EpisodeMeta


@dataclass(frozen=True)
class EpisodeEntry:
    path: Path
    id: str  # from the file name, which is what every folder operation addresses
    meta: EpisodeMeta | None  # None when the metadata cannot be read
    frames: int | None
    duration_s: float | None  # frames / control_hz: last minus first log time plus one control period
    error: str = ""  # "" for a good file, otherwise why it is not a usable episode

    @property
    def ok(self) -> bool:
        return not self.error


def _duration(first_ns: int, last_ns: int, frames: int, hz: float) -> float:
    return (last_ns - first_ns) / 1e9 + 1.0 / hz if frames else 0.0


def _not_a_file(path: Path) -> str:
    if path.is_symlink() and path.resolve().parent != path.parent.resolve():
        return f"symlink to {path.resolve()}, outside the folder"
    return "" if path.is_file() else "not a regular file"


def _id_problem(entry_id: str, meta: EpisodeMeta) -> str:
    return "" if meta.id == entry_id else f"file name says id {entry_id!r} but its metadata says {meta.id!r}"


def _entry(path: Path, read: Callable[[Path, str], EpisodeEntry]) -> EpisodeEntry:
    """``read(path, id)``, with anything wrong with the file turned into the entry's error."""
    entry_id = id_of(path)
    problem = _not_a_file(path)
    if problem:
        return EpisodeEntry(path, entry_id, None, None, None, problem)
    try:
        return read(path, entry_id)
    except EpisodeError as e:
        try:
            meta = read_meta(path)  # a file can have good metadata and bad frames
        except EpisodeError:
            meta = None
        return EpisodeEntry(path, entry_id, meta, None, None, e.reason)


def _from_summary(path: Path, entry_id: str) -> EpisodeEntry:
    summary = read_summary(path)
    meta = summary.meta
    missing = [t for t in required_topics(meta) if t not in summary.message_counts]
    counts = {t: summary.message_counts[t] for t in required_topics(meta) if t not in missing}
    frames = summary.message_counts.get(TOPIC_CAMERA["static"])
    duration = None if frames is None else _duration(summary.start_ns, summary.end_ns, frames, meta.control_hz)
    if missing:
        error = f"missing channel {missing[0]}"
    elif len(set(counts.values())) != 1:
        error = f"frame count mismatch between channels: {counts}"
    elif frames == 0:
        error = "episode has no frames"
    else:
        error = _id_problem(entry_id, meta)
    return EpisodeEntry(path, entry_id, meta, frames, duration, error)


def _from_episode(path: Path, entry_id: str) -> EpisodeEntry:
    episode = check_episode(path)  # decoded images are checked, not kept: a long recording fits in memory
    meta, times = episode.meta, episode.timestamps_ns
    duration = _duration(int(times[0]), int(times[-1]), len(episode), meta.control_hz)
    return EpisodeEntry(path, entry_id, meta, len(episode), duration, _id_problem(entry_id, meta))


def summary_entry(path: Path) -> EpisodeEntry:
    """The cheap entry: metadata, frames and duration from the summary, plus the checks the summary
    allows (every required channel present with the same message count, at least one frame)."""
    return _entry(path, _from_summary)


def full_entry(path: Path) -> EpisodeEntry:
    """The thorough entry: every message read, checked and decoded (``check_episode``)."""
    return _entry(path, _from_episode)
