"""Turning a ``*.mcap.partial`` left by a killed recorder into a valid episode, or setting it aside.

A partial file has the metadata record first, then fsynced chunks, then possibly a torn chunk that
was being written when the process died. The stream reader reads records in order, so everything up
to the torn record is intact; the frames whose messages on *every* channel survived become
``<id>.mcap`` with ``recovered=True``. The partial itself always ends up in ``quarantine/`` next to a
``.reason.txt`` -- recovery never deletes data, and a quarantined file is never read as an episode
(readers only look at ``*.mcap``), so it is never silently fed to training.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from grmg.episodes.channels import required_topics
from grmg.episodes.errors import EpisodeError
from grmg.episodes.locks import claim
from grmg.episodes.mcapio import EpisodeMcap, durable_mkdir, fsync_dir, publish
from grmg.episodes.reader import check_channels, check_episode, scan
from grmg.episodes.writer import EPISODE_SUFFIX, PARTIAL_SUFFIX, WriterConfig

QUARANTINE = "quarantine"


@dataclass(frozen=True)
class RecoveryResult:
    partial: Path  # where the partial file was
    quarantined: Path  # where it is now
    recovered: Path | None  # the new episode, or None when nothing was recoverable
    frames: int  # frames in the recovered episode
    reason: str  # what happened, also written to <quarantined>.reason.txt


def quarantine(path: Path, reason: str) -> Path:
    qdir = path.parent / QUARANTINE
    durable_mkdir(qdir)
    target = qdir / path.name
    k = 1
    while target.exists() or target.with_name(target.name + ".reason.txt").exists():
        target = qdir / f"{path.name}.{k}"
        k += 1
    note = target.with_name(target.name + ".reason.txt")
    with open(note, "w") as fh:
        fh.write(reason + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(path, target)
    fsync_dir(qdir)
    fsync_dir(path.parent)
    return target


def recover_partial(path: str | Path, config: WriterConfig | None = None) -> RecoveryResult:
    """Recover the complete frames of one partial file, then quarantine the partial (see module doc).
    The partial's lock is held throughout, so a live writer's file is refused and two processes
    opening the folder at once never both work on one file."""
    path = Path(path)
    if not path.name.endswith(PARTIAL_SUFFIX):
        raise ValueError(f"{path}: not a {PARTIAL_SUFFIX} file")
    with claim(path) as held:
        if held is None:
            if not path.exists():
                raise FileNotFoundError(f"{path}: no such file (saved, discarded or recovered meanwhile)")
            raise EpisodeError(path, "still being recorded by a live writer (file is locked)")
        return _recover_claimed(path, config)


def _recover_claimed(path: Path, config: WriterConfig | None) -> RecoveryResult:
    """``recover_partial`` for a partial whose lock the caller holds."""

    def give_up(reason: str) -> RecoveryResult:
        return RecoveryResult(path, quarantine(path, f"not recovered: {reason}"), None, 0, reason)

    try:
        raw = scan(path, tolerate_truncation=True)
    except EpisodeError as e:
        return give_up(e.reason)
    if raw.meta is None:
        return give_up(f"no episode metadata record ({raw.error or 'file ends before it'})")
    if not any(raw.messages.values()):  # the first chunk also holds the channel records
        return give_up(f"no complete frame ({raw.error or 'file has no messages'})")
    try:
        check_channels(path, raw)
    except EpisodeError as e:
        return give_up(e.reason)
    meta = raw.meta
    topics = required_topics(meta)
    by_step = {t: {m.sequence: (m.log_time, m.data) for m in raw.messages[t]} for t in topics}
    n = 0  # frames 0..n-1 have a message on every channel
    while all(n in by_step[t] for t in topics):
        n += 1
    if n == 0:
        return give_up(f"no complete frame ({raw.error or 'file has no messages'})")
    final = path.parent / (meta.id + EPISODE_SUFFIX)
    if final.exists():
        return give_up(f"{final.name} already exists (recovered or saved before)")

    tmp = path.parent / (meta.id + ".mcap.recovering")
    with open(tmp, "wb") as fh:
        out = EpisodeMcap(fh, meta.with_(recovered=True), (config or WriterConfig()).chunk_size)
        for step in range(n):
            for topic in topics:
                log_time, data = by_step[topic][step]
                out.add(topic, step, log_time, data)
        out.finish(None)
    try:
        check_episode(tmp)  # never publish something the reader would reject
    except EpisodeError as e:
        tmp.unlink()  # a copy we just made; the partial itself is kept
        return give_up(f"rebuilt file failed validation: {e.reason}")
    publish(tmp, final)
    dropped = max((len(raw.messages[t]) for t in topics), default=0) - n
    tail = raw.error or "no footer"
    reason = f"recovered {n} complete frames into {final.name}; {dropped} partly read frames dropped; {tail}"
    return RecoveryResult(path, quarantine(path, reason), final, n, reason)


def recover_folder(folder: str | Path) -> list[RecoveryResult]:
    """Recover every partial in a folder that no live writer holds: call when opening a recordings folder.
    Partials that a live writer holds, or that are saved or discarded while we look, are left alone."""
    results = []
    for partial in sorted(Path(folder).glob("*" + PARTIAL_SUFFIX)):
        with claim(partial) as held:
            if held is not None:
                results.append(_recover_claimed(partial, None))
    return results
