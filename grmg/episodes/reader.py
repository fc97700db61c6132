"""Reading a finished episode back into NumPy arrays, with errors that say which file and why.

``read_episode`` streams the whole file once (it needs every message anyway) and checks it against
the schema: MCAP magic, a complete file (footer present), the metadata record and its schema
version, every required channel with the expected schema, and the same steps on every channel.
``read_meta`` only seeks to the summary's metadata index, so listing a folder of episodes is cheap.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zstandard
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

from grmg.episodes.channels import CHANNELS, TOPIC_ACTION, TOPIC_CAMERA, TOPIC_EE_POSE, TOPIC_STATE
from grmg.episodes.channels import required_topics as _required
from grmg.episodes.codec import decode_action, decode_jpeg, decode_pose, decode_state
from grmg.episodes.errors import EpisodeError
from grmg.episodes.schema import METADATA_NAME, EpisodeMeta
from grmg.sim.cameras import CAMERAS

MAGIC = b"\x89MCAP0\r\n"  # at the start and at the very end of every complete MCAP file
# Everything the mcap library or a damaged byte stream can raise while parsing records.
PARSE_ERRORS = (McapError, EndOfFile, InvalidMagic, ValueError, struct.error, KeyError, zstandard.ZstdError)


@dataclass
class Episode:
    """One episode in memory. States and actions are float64, exactly as recorded."""

    meta: EpisodeMeta
    images: dict[str, np.ndarray]  # camera -> (N, H, W, 3) uint8 (JPEG-decoded)
    states: np.ndarray | None  # (N, 15) ee_pos, ee_quat wxyz, gripper, joints; None for 'video'
    ee_poses: np.ndarray | None  # (N, 7) x, y, z, qw, qx, qy, qz from /ee_pose; None for 'video'
    actions: np.ndarray | None  # (N, 7); None for 'no_action'
    timestamps_ns: np.ndarray  # (N,) int64 log time of each step
    jpegs: dict[str, list[bytes]] = field(default_factory=dict)  # camera -> JPEG payloads (decode_images=False)

    def __len__(self) -> int:
        return len(self.timestamps_ns)


@dataclass
class RawEpisode:
    """The undecoded content of an episode file: what both the reader and the recovery pass need."""

    meta: EpisodeMeta | None
    channels: dict[str, tuple[Channel, Schema | None]]  # topic -> channel, schema
    messages: dict[str, list[Message]]  # topic -> messages in file order
    complete: bool  # a footer was read: the file was finished
    error: str = ""  # why reading stopped early ("" when it did not)


def scan(path: Path, tolerate_truncation: bool) -> RawEpisode:
    """Stream every record. With ``tolerate_truncation`` a damaged tail ends the scan (keeping what
    came before it) instead of raising; a missing or bad magic always raises."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: dict[int, list[Message]] = {}
    meta_record: dict[str, str] | None = None
    complete, error = False, ""
    try:
        fh = open(path, "rb")  # noqa: SIM115 -- closed in finally below
    except OSError as e:
        raise EpisodeError(path, f"cannot open: {e}") from None
    try:
        if fh.read(8) != MAGIC:
            raise EpisodeError(path, "not an MCAP file (bad magic)")
        fh.seek(0)
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.setdefault(record.channel_id, []).append(record)
                elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                    meta_record = dict(record.metadata)  # the last one wins: save() rewrites it
                elif isinstance(record, Footer):
                    complete = True
        except PARSE_ERRORS as e:
            error = f"truncated or corrupt after byte {fh.tell()} ({type(e).__name__}{f': {e}' if str(e) else ''})"
            if not tolerate_truncation:
                raise EpisodeError(path, error) from None
    finally:
        fh.close()
    meta = None
    if meta_record is not None:
        try:
            meta = EpisodeMeta.from_record(meta_record)
        except ValueError as e:
            raise EpisodeError(path, f"bad episode metadata: {e}") from None
    by_topic = {ch.topic: (ch, schemas.get(ch.schema_id)) for ch in channels.values()}
    msgs = {ch.topic: messages.get(cid, []) for cid, ch in channels.items()}
    return RawEpisode(meta, by_topic, msgs, complete, error)


def check_channels(path: Path, raw: RawEpisode) -> None:
    """Every required channel present with the documented schema and encodings."""
    assert raw.meta is not None
    for topic in _required(raw.meta):
        if topic not in raw.channels:
            raise EpisodeError(path, f"missing channel {topic}")
        channel, schema = raw.channels[topic]
        spec = CHANNELS[topic]
        got = (schema.name, schema.encoding) if schema else None
        if got != (spec.schema_name, spec.schema_encoding) or channel.message_encoding != spec.message_encoding:
            raise EpisodeError(
                path,
                f"channel {topic} has schema {got} / encoding {channel.message_encoding!r}; expected "
                f"({spec.schema_name!r}, {spec.schema_encoding!r}) / {spec.message_encoding!r}",
            )


def read_episode(path: str | Path, decode_images: bool = True) -> Episode:
    """Read and validate a finished ``<id>.mcap`` episode.

    ``decode_images=False`` leaves ``images`` empty and returns the JPEG payloads in ``jpegs``
    instead: data loaders that decode on demand (and resize) should not pay for decoding twice."""
    return _read(Path(path), "decode" if decode_images else "jpeg")


def check_episode(path: str | Path) -> Episode:
    """Everything ``read_episode`` checks, every image decoded, but no image kept (``images`` and
    ``jpegs`` are empty): verifying a long recording then needs memory for its compressed messages,
    not for its decoded frames, which are about ten times larger (a 10-minute recording at 128 px
    decodes to 590 MB)."""
    return _read(Path(path), "check")


def _check_images(cam: str, payloads: Iterable[bytes]) -> None:
    """Decode each image and drop it; all must have one size, as stacking them would demand."""
    sizes = {decode_jpeg(data).shape for data in payloads}
    if len(sizes) > 1:
        raise ValueError(f"{TOPIC_CAMERA[cam]} holds images of different sizes: {sorted(sizes)}")


def _read(path: Path, images_mode: str) -> Episode:
    """``images_mode``: "decode" (keep the decoded images), "jpeg" (keep the payloads), "check"."""
    raw = scan(path, tolerate_truncation=False)
    if not raw.complete:
        raise EpisodeError(path, "truncated: no MCAP footer (an unfinished recording? see recover_partial)")
    if raw.meta is None:
        raise EpisodeError(path, f"no {METADATA_NAME!r} metadata record")
    check_channels(path, raw)
    topics = _required(raw.meta)
    counts = {t: len(raw.messages[t]) for t in topics}
    if len(set(counts.values())) != 1:
        raise EpisodeError(path, f"frame count mismatch between channels: {counts}")
    n = next(iter(counts.values()))
    if n == 0:
        raise EpisodeError(path, "episode has no frames")
    times = None
    for topic in topics:
        msgs = raw.messages[topic]
        if [m.sequence for m in msgs] != list(range(n)):
            raise EpisodeError(path, f"channel {topic} does not hold steps 0..{n - 1} in order")
        t = np.array([m.log_time for m in msgs], dtype=np.int64)
        if times is not None and not np.array_equal(t, times):
            raise EpisodeError(path, f"channel {topic} timestamps differ from {topics[0]}")
        times = t
    try:
        images, jpegs = {}, {}
        for cam in CAMERAS:
            msgs = [CompressedImage.FromString(m.data) for m in raw.messages[TOPIC_CAMERA[cam]]]
            if any(msg.frame_id != cam for msg in msgs):
                raise ValueError(f"{TOPIC_CAMERA[cam]} has a frame_id other than {cam!r}")
            if any(msg.format.lower() not in ("jpeg", "jpg") for msg in msgs):
                raise ValueError(f"{TOPIC_CAMERA[cam]} holds a format other than jpeg")
            if images_mode == "decode":
                images[cam] = np.stack([decode_jpeg(msg.data) for msg in msgs])
            elif images_mode == "jpeg":
                jpegs[cam] = [msg.data for msg in msgs]
            else:
                _check_images(cam, (msg.data for msg in msgs))
        has_state = TOPIC_STATE in topics
        states = np.stack([decode_state(m.data) for m in raw.messages[TOPIC_STATE]]) if has_state else None
        poses = np.stack([decode_pose(m.data) for m in raw.messages[TOPIC_EE_POSE]]) if has_state else None
        has_action = TOPIC_ACTION in topics
        actions = np.stack([decode_action(m.data) for m in raw.messages[TOPIC_ACTION]]) if has_action else None
    except (ValueError, KeyError, TypeError) as e:
        raise EpisodeError(path, f"cannot decode messages: {e}") from None
    assert times is not None
    return Episode(raw.meta, images, states, poses, actions, times, jpegs)


@dataclass(frozen=True)
class EpisodeSummary:
    """What the MCAP summary section says about an episode, read without touching any message."""

    meta: EpisodeMeta
    message_counts: dict[str, int]  # topic -> number of messages (summary statistics)
    start_ns: int  # log time of the first message
    end_ns: int  # log time of the last message


def _read_index(path: Path) -> tuple[Summary | None, EpisodeMeta]:
    """The summary section (None when the file has none) and the last episode metadata record."""
    try:
        with open(path, "rb") as fh:
            if fh.read(8) != MAGIC:
                raise EpisodeError(path, "not an MCAP file (bad magic)")
            size = fh.seek(0, io.SEEK_END)
            fh.seek(max(size - len(MAGIC), 0))
            if size < 2 * len(MAGIC) or fh.read(len(MAGIC)) != MAGIC:  # a torn tail loses the closing magic
                raise EpisodeError(path, "truncated: the file does not end with the MCAP footer magic")
            fh.seek(0)
            reader = SeekingReader(fh)
            summary = reader.get_summary()
            records = [m for m in reader.iter_metadata() if m.name == METADATA_NAME]
    except EpisodeError:
        raise
    except OSError as e:
        raise EpisodeError(path, f"cannot open: {e}") from None
    except PARSE_ERRORS as e:
        raise EpisodeError(path, f"truncated or corrupt ({type(e).__name__}: {e})") from None
    if not records:
        raise EpisodeError(path, f"no {METADATA_NAME!r} metadata record")
    try:
        return summary, EpisodeMeta.from_record(dict(records[-1].metadata))
    except ValueError as e:
        raise EpisodeError(path, f"bad episode metadata: {e}") from None


def read_meta(path: str | Path) -> EpisodeMeta:
    """The episode's metadata from the summary index only (no message data is read)."""
    return _read_index(Path(path))[1]


def read_summary(path: str | Path) -> EpisodeSummary:
    """The metadata and the per-channel message statistics, still without reading any message, so
    listing a folder of long episodes stays cheap."""
    path = Path(path)
    summary, meta = _read_index(path)
    if summary is None or summary.statistics is None:
        raise EpisodeError(path, "no summary statistics (the file was not written by grmg.episodes)")
    stats = summary.statistics
    counts = {ch.topic: stats.channel_message_counts.get(cid, 0) for cid, ch in summary.channels.items()}
    return EpisodeSummary(meta, counts, stats.message_start_time, stats.message_end_time)
