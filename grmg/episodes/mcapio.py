"""Low-level MCAP output shared by the episode writer and the recovery pass, plus durable-file helpers.

Both need the same thing: a file with the episode's channels registered, the metadata record written
*first* (so a crashed, footer-less partial file still says what it is), raw messages appended with
``sequence`` = step index, and an fsync that makes everything written so far survive a power cut.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

from mcap.writer import CompressionType, Writer

from grmg.episodes.channels import CHANNELS, required_topics
from grmg.episodes.schema import METADATA_NAME, EpisodeMeta


class EpisodeMcap:
    """An MCAP writer with the episode's schemas and channels registered on an open binary file."""

    def __init__(self, fh: BinaryIO, meta: EpisodeMeta, chunk_size: int) -> None:
        self.fh = fh
        self.topics = required_topics(meta)
        self.writer = Writer(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library="grmg-episodes")
        self.channel_ids: dict[str, int] = {}
        for topic in self.topics:
            spec = CHANNELS[topic]
            schema_id = self.writer.register_schema(spec.schema_name, spec.schema_encoding, spec.schema_data)
            self.channel_ids[topic] = self.writer.register_channel(topic, spec.message_encoding, schema_id)
        self.writer.add_metadata(METADATA_NAME, meta.to_record())
        self.sync()

    def add(self, topic: str, step: int, log_time_ns: int, data: bytes) -> None:
        self.writer.add_message(self.channel_ids[topic], log_time_ns, data, log_time_ns, sequence=step)

    def sync(self) -> None:
        """Close the chunk in progress, push it to the file and fsync: after this returns, every message
        added so far can be recovered even if the process is killed or the machine loses power."""
        self.writer.flush()
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def finish(self, final_meta: EpisodeMeta | None) -> None:
        """Write the final metadata record (readers take the *last* "episode" record), the summary
        and footer, then fsync. Does not close the file."""
        self.writer.flush()
        if final_meta is not None:
            self.writer.add_metadata(METADATA_NAME, final_meta.to_record())
        self.writer.finish()
        self.fh.flush()
        os.fsync(self.fh.fileno())


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new directory entry in ``folder`` durable."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def publish(tmp: Path, final: Path) -> None:
    """Atomically move a fully written, fsynced file into place, refusing to overwrite an episode."""
    if final.exists():
        raise FileExistsError(f"{final} already exists; refusing to overwrite an episode")
    os.replace(tmp, final)
    fsync_dir(final.parent)


def durable_mkdir(path: Path) -> None:
    """Create a directory (if needed) and make its entry in the parent durable."""
    if not path.is_dir():
        path.mkdir(parents=True, exist_ok=True)
        fsync_dir(path.parent)
