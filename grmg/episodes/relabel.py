"""Hindsight labelling: give an episode a new instruction, or take its instruction away.

The label lives in the ``episode`` metadata record, but an MCAP file cannot be edited in place
without risking the recording, so a relabel writes a complete new file next to the original,
``<id>.mcap.relabel``, copying every schema, channel, message and attachment record as the bytes it
read (only the chunks around them are compressed again), then fsyncs it, checks it with
``check_episode``, and renames it over ``<id>.mcap`` with ``os.replace``. A process killed at any
moment leaves either the old file or the new one, complete; a leftover ``.relabel`` copy is removed
(or quarantined, if its original has vanished) by ``clean_relabel_leftovers`` when the folder is
next opened. From its creation to its rename the copy holds an exclusive ``flock``
(``locks.create_locked``), so a concurrent open of the folder never removes a live copy.

``task`` is kept as it is: it names what the episode *does* (what the expert was asked to do, what a
success predicate checked), which a change of wording does not change; clearing the text of a
``full`` episode turns it into play-like ``no_text`` data of the same task.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from grmg.episodes.errors import EpisodeError
from grmg.episodes.labels import validate_label
from grmg.episodes.layout import RELABEL_SUFFIX, episode_path
from grmg.episodes.locks import claim, create_locked
from grmg.episodes.mcapio import fsync_dir
from grmg.episodes.reader import PARSE_ERRORS, check_episode, read_meta
from grmg.episodes.recovery import quarantine
from grmg.episodes.schema import METADATA_NAME, EpisodeMeta
from grmg.episodes.writer import WriterConfig


def relabelled_meta(meta: EpisodeMeta, text: str | None) -> EpisodeMeta:
    """The metadata after a relabel: ``full`` <-> ``no_text`` for episodes with actions; a ``no_action``
    episode may get a new text but never lose it (with neither actions nor text nothing can train on it)."""
    if text is None:
        if not meta.has_actions:
            raise ValueError(
                f"episode {meta.id!r} is 'no_action' (it has no actions): its label cannot be cleared, "
                "because an episode with neither actions nor text is useless for training; give it a new "
                "label or trash it"
            )
        return meta.with_(annotation="no_text", instruction="")
    annotation = "full" if meta.has_actions else "no_action"
    return meta.with_(annotation=annotation, instruction=validate_label(text))


def relabel(folder: str | Path, episode_id: str, text: str | None) -> EpisodeMeta:
    """Set (``text``) or clear (``None``) the instruction of ``<folder>/<id>.mcap``; returns the new
    metadata. Atomic and byte-preserving (see the module doc). A relabel to the current label writes
    nothing."""
    path = episode_path(folder, episode_id)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no episode {episode_id!r} in {Path(folder)}")
    meta = read_meta(path)
    new = relabelled_meta(meta, text)
    if new == meta:
        return meta
    tmp = path.with_name(path.name + RELABEL_SUFFIX)
    fh = _open_locked(tmp, path)
    try:
        try:
            _copy_with_meta(path, fh, new)
            fh.flush()
            os.fsync(fh.fileno())
            check_episode(tmp)  # never replace a good episode by something the reader would reject
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        os.replace(tmp, path)
        fsync_dir(path.parent)
    finally:
        fh.close()  # releases the lock, after the rename
    return new


def _open_locked(tmp: Path, original: Path) -> BinaryIO:
    """Create the relabel copy and lock it; a stale copy from a killed relabel is removed first."""
    for _ in range(2):
        try:
            return create_locked(tmp)
        except FileExistsError:
            with claim(tmp) as stale:
                if stale is None and tmp.exists():
                    raise EpisodeError(original, "is being relabelled by another process right now") from None
                if stale is not None:
                    tmp.unlink()  # a killed relabel's copy: the original is intact, the copy is worthless
    raise EpisodeError(original, f"cannot create {tmp.name}: it keeps reappearing")


def _copy_with_meta(src: Path, out: BinaryIO, meta: EpisodeMeta) -> None:
    """Copy every record of ``src`` into a new MCAP on ``out``; the episode metadata record is replaced
    by ``meta`` and written first, as the writer does. Summary and index records are rebuilt."""
    writer = Writer(out, chunk_size=WriterConfig().chunk_size, compression=CompressionType.ZSTD)
    schema_ids: dict[int, int] = {0: 0}  # schema id 0 means "no schema"
    channel_ids: dict[int, int] = {}
    try:
        with open(src, "rb") as fh:
            for record in StreamReader(fh, validate_crcs=True).records:
                if isinstance(record, Header):
                    writer.start(profile=record.profile, library=record.library)
                    writer.add_metadata(METADATA_NAME, meta.to_record())
                elif isinstance(record, Schema) and record.id not in schema_ids:  # the summary repeats them
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel) and record.id not in channel_ids:
                    channel_ids[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schema_ids[record.schema_id], dict(record.metadata)
                    )
                elif isinstance(record, Message):
                    writer.add_message(
                        channel_ids[record.channel_id],
                        record.log_time,
                        record.data,
                        record.publish_time,
                        record.sequence,
                    )
                elif isinstance(record, Metadata) and record.name != METADATA_NAME:
                    writer.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, Attachment):
                    writer.add_attachment(
                        record.create_time, record.log_time, record.name, record.media_type, record.data
                    )
    except PARSE_ERRORS as e:
        raise EpisodeError(src, f"cannot relabel, the file is damaged ({type(e).__name__}: {e})") from None
    writer.finish()


def clean_relabel_leftovers(folder: str | Path) -> list[str]:
    """Deal with the copies of relabels that were killed before their rename (see the module doc);
    returns one line per file handled. Copies held by a live relabel are left alone."""
    notes = []
    for tmp in sorted(Path(folder).glob("*" + RELABEL_SUFFIX)):
        if not tmp.is_file():
            continue
        with claim(tmp) as held:
            if held is None:
                continue
            original = tmp.with_name(tmp.name[: -len(RELABEL_SUFFIX)])
            if original.is_file():
                tmp.unlink()
                notes.append(f"removed {tmp.name}: a relabel was interrupted; {original.name} is unchanged")
            else:
                reason = f"a relabel was interrupted and {original.name} is gone: this may be the only copy"
                target = quarantine(tmp, reason)
                notes.append(f"quarantined {tmp.name} to {target}: {reason}")
    if notes:
        fsync_dir(Path(folder))
    return notes
