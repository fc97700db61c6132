"""Episode files end to end: real simulator observations, real MCAP files, a real SIGKILL."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from grmg.episodes import (
    EpisodeError,
    EpisodeMeta,
    EpisodeWriter,
    new_episode_id,
    read_episode,
    read_meta,
    recover_folder,
    recover_partial,
    validate_id,
)
from grmg.episodes.channels import CHANNELS, required_topics
from grmg.episodes.codec import encode_step
from grmg.episodes.reader import check_episode
from grmg.sim.env import EnvConfig, TabletopEnv

REPO = Path(__file__).resolve().parents[1]


def make_meta(**overrides) -> EpisodeMeta:
    fields = dict(
        id=new_episode_id(),
        instruction="open the drawer",
        annotation="full",
        task="open_drawer",
        variant="A",
        seed=3,
        embodiment="arm",
        source="expert",
        control_hz=10.0,
    )
    fields.update(overrides)
    return EpisodeMeta(**fields)


def sim_frames(n: int = 12, image_size: int = 64) -> list:
    """``n`` real observations and the actions taken from them (shared with the folder tests)."""
    env = TabletopEnv(EnvConfig(render=True, image_size=image_size))
    obs = env.reset(seed=3)
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        action = np.concatenate([rng.uniform(-0.02, 0.02, 3), rng.uniform(-0.1, 0.1, 3), [float(i < n // 2)]])
        out.append((obs, action))
        obs = env.step(action)
    env.close()
    return out


@pytest.fixture(scope="module")
def frames():
    """12 real observations and the actions taken from them."""
    return sim_frames()


def write(folder: Path, meta: EpisodeMeta, frames, with_actions: bool = True, success: bool | None = True) -> Path:
    with EpisodeWriter(folder, meta) as w:
        for obs, action in frames:
            w.add_frame(obs, action if with_actions else None)
        return w.save(success=success)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / max(mse, 1e-12)))


def test_round_trip_every_channel_and_field(tmp_path, frames):
    meta = make_meta()
    path = write(tmp_path, meta, frames, success=True)
    assert path == tmp_path / f"{meta.id}.mcap" and not (tmp_path / f"{meta.id}.mcap.partial").exists()
    ep = read_episode(path)
    assert ep.meta == meta.with_(success=True)
    assert read_meta(path) == ep.meta
    n = len(frames)
    assert len(ep) == n
    for cam in ("static", "wrist"):
        want = np.stack([obs.images[cam] for obs, _ in frames])
        assert ep.images[cam].shape == want.shape == (n, 64, 64, 3) and ep.images[cam].dtype == np.uint8
        assert psnr(ep.images[cam], want) > 28, "JPEG q90 should be well within tolerance"
    # State and action are float64 and come back exactly (JSON with round-trip float repr).
    want_states = np.stack([np.concatenate([o.ee_pos, o.ee_quat, [o.gripper], o.joints]) for o, _ in frames])
    assert ep.states.dtype == np.float64 and np.array_equal(ep.states, want_states)
    assert np.array_equal(ep.actions, np.stack([a for _, a in frames]))
    assert np.array_equal(ep.ee_poses, want_states[:, :7])
    steps = np.diff(ep.timestamps_ns)
    assert np.all(steps == steps[0]) and abs(steps[0] - 100_000_000) <= 1

    # The file is readable by the plain mcap reader, with the documented schemas and encodings.
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {ch.topic: ch for ch in summary.channels.values()}
        assert set(topics) == set(CHANNELS)
        for topic, ch in topics.items():
            schema = summary.schemas[ch.schema_id]
            assert (schema.name, schema.encoding, ch.message_encoding) == (
                CHANNELS[topic].schema_name,
                CHANNELS[topic].schema_encoding,
                CHANNELS[topic].message_encoding,
            )
        assert summary.statistics.message_count == 5 * n


def test_protobuf_schemas_decode_from_the_file_alone(tmp_path, frames):
    """What Foxglove does: build message classes from the embedded FileDescriptorSet, not our code."""
    from google.protobuf import descriptor_pool, message_factory
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    path = write(tmp_path, make_meta(), frames[:2])
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(topics=["/camera/wrist", "/ee_pose"]):
            pool = descriptor_pool.DescriptorPool()
            for fd in FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            msg = cls.FromString(message.data)
            assert msg.frame_id == ("wrist" if channel.topic == "/camera/wrist" else "world")


def test_no_action_and_no_text_episodes(tmp_path, frames):
    no_action = make_meta(annotation="no_action", embodiment="hand", instruction="push the red block left")
    ep = read_episode(write(tmp_path, no_action, frames[:4], with_actions=False, success=None))
    assert ep.actions is None and ep.meta.success is None and len(ep) == 4
    no_text = make_meta(annotation="no_text", instruction="", source="play", task="")
    ep = read_episode(write(tmp_path, no_text, frames[:4]))
    assert ep.meta.instruction == "" and ep.actions.shape == (4, 7)
    with EpisodeWriter(tmp_path, make_meta()) as w, pytest.raises(ValueError, match="needs one"):
        w.add_frame(frames[0][0], None)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("annotation", "partial", "annotation"),
        ("embodiment", "robot", "embodiment"),
        ("source", "web", "source"),
        ("control_hz", 0.0, "control_hz"),
        ("control_hz", float("nan"), "control_hz"),
        ("seed", "3", "seed"),
        ("success", "yes", "success"),
        ("recovered", 1, "recovered"),
        ("created", "yesterday", "created"),
        ("id", "../evil", "id"),
        ("id", "a/b", "id"),
        ("id", "", "id"),
        ("instruction", "", "instruction"),  # 'full' needs text
        ("schema_version", 2, "schema_version"),
    ],
)
def test_invalid_meta_rejected(field, value, match):
    with pytest.raises(ValueError, match=match) as info:
        make_meta(**{field: value})
    assert repr(value) in str(info.value)


def test_meta_record_round_trip_and_bad_records():
    meta = make_meta(success=False, seed=None, interrupted=True)
    record = meta.to_record()
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in record.items())
    assert EpisodeMeta.from_record(record) == meta
    with pytest.raises(ValueError, match="schema_version"):
        EpisodeMeta.from_record({**record, "schema_version": "99"})
    with pytest.raises(ValueError, match=r"'success'.*'maybe'"):
        EpisodeMeta.from_record({**record, "success": "maybe"})
    with pytest.raises(ValueError, match="missing fields"):
        EpisodeMeta.from_record({k: v for k, v in record.items() if k != "task"})
    assert validate_id(new_episode_id())


def test_foreign_and_truncated_files_raise_episode_error(tmp_path, frames):
    junk = tmp_path / "random.mcap"
    junk.write_bytes(np.random.default_rng(0).bytes(4096))
    text = tmp_path / "notes.mcap"
    text.write_text("these are my notes, not an episode\n")
    for path in (junk, text):
        for read in (read_episode, read_meta):
            with pytest.raises(EpisodeError, match="bad magic") as info:
                read(path)
            assert str(path) in str(info.value)
    good = write(tmp_path, make_meta(), frames)
    data = good.read_bytes()
    for cut in (len(data) - 10, len(data) // 2, 40):
        cut_path = tmp_path / f"cut{cut}.mcap"
        cut_path.write_bytes(data[:cut])
        for read in (read_episode, read_meta):
            with pytest.raises(EpisodeError, match="truncated") as info:
                read(cut_path)
            assert str(cut_path) in str(info.value)


def forge(path: Path, record: dict[str, str], frames, topics: tuple[str, ...], drop_last_of: str = "") -> Path:
    """Write an MCAP file by hand with the plain mcap writer, to produce files our writer never would."""
    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start()
        ids = {}
        for topic in topics:
            spec = CHANNELS[topic]
            schema_id = writer.register_schema(spec.schema_name, spec.schema_encoding, spec.schema_data)
            ids[topic] = writer.register_channel(topic, spec.message_encoding, schema_id)
        writer.add_metadata("episode", record)
        for step, (obs, action) in enumerate(frames):
            t = step * 100_000_000
            for topic, data in encode_step(obs, action, topics, t, 90):
                if not (topic == drop_last_of and step == len(frames) - 1):
                    writer.add_message(ids[topic], t, data, t, sequence=step)
        writer.finish()
    return path


def test_wrong_schema_version_missing_channel_and_count_mismatch(tmp_path, frames):
    meta = make_meta()
    record = meta.to_record()
    topics = required_topics(meta)
    v2 = forge(tmp_path / "v2.mcap", {**record, "schema_version": "2"}, frames[:3], topics)
    for read in (read_episode, read_meta):
        with pytest.raises(EpisodeError, match="schema_version") as info:
            read(v2)
        assert str(v2) in str(info.value)
    no_wrist = forge(tmp_path / "nowrist.mcap", record, frames[:3], tuple(t for t in topics if t != "/camera/wrist"))
    with pytest.raises(EpisodeError, match="missing channel /camera/wrist") as info:
        read_episode(no_wrist)
    assert str(no_wrist) in str(info.value)
    short = forge(tmp_path / "short.mcap", record, frames[:3], topics, drop_last_of="/state")
    with pytest.raises(EpisodeError, match="frame count mismatch") as info:
        read_episode(short)
    assert str(short) in str(info.value) and "'/state': 2" in str(info.value)
    assert read_episode(forge(tmp_path / "ok.mcap", record, frames[:3], topics)).meta == meta


def test_check_episode_checks_what_read_episode_does_without_keeping_images(tmp_path, frames):
    path = write(tmp_path, make_meta(), frames)
    full, checked = read_episode(path), check_episode(path)
    assert checked.images == {} and checked.jpegs == {} and len(checked) == len(full)
    assert np.array_equal(checked.states, full.states) and np.array_equal(checked.actions, full.actions)
    halves = [(replace(obs, images={c: cv2.resize(im, (32, 32)) for c, im in obs.images.items()}) if i >= 6 else obs, a)
              for i, (obs, a) in enumerate(frames)]  # fmt: skip
    mixed = write(tmp_path, make_meta(), halves)
    for read in (read_episode, check_episode):
        with pytest.raises(EpisodeError, match="cannot decode messages") as info:
            read(mixed)
        assert str(mixed) in str(info.value)


CHILD = textwrap.dedent(
    """
    import os, sys
    os.environ.setdefault("MUJOCO_GL", "egl")
    import numpy as np
    from grmg.episodes import EpisodeMeta, EpisodeWriter
    from grmg.sim.env import EnvConfig, TabletopEnv

    folder = sys.argv[1]
    env = TabletopEnv(EnvConfig(render=True, image_size=64))
    def meta(i):
        return EpisodeMeta(id=f"ep{i}", annotation="no_text", embodiment="arm", source="play", control_hz=10.0)
    obs = env.reset(seed=0)
    with EpisodeWriter(folder, meta(0)) as w:
        for _ in range(5):
            w.add_frame(obs, [0.01, 0, 0, 0, 0, 0, 1])
            obs = env.step([0.01, 0, 0, 0, 0, 0, 1])
        print("SAVED", w.save(success=True), flush=True)
    w = EpisodeWriter(folder, meta(1))
    durable, step = 0, 0
    while True:  # record until killed
        action = [0.01 * np.sin(step / 5), 0.01 * np.cos(step / 5), 0, 0, 0, 0.05, 1]
        w.add_frame(obs, action)
        obs = env.step(action)
        step += 1
        if w.durable_frames != durable:
            durable = w.durable_frames
            print("DURABLE", durable, flush=True)
    """
)


def test_sigkill_mid_episode_keeps_earlier_episode_and_recovers_partial(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl"}
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env, cwd=REPO
    )
    saved, digest, durable = None, None, 0
    deadline = time.monotonic() + 120
    try:
        while durable < 25 and time.monotonic() < deadline:
            line = child.stdout.readline()
            assert line, f"child exited early with {child.poll()}"
            word, value = line.split()
            if word == "SAVED":
                saved = Path(value)
                digest = hashlib.sha256(saved.read_bytes()).hexdigest()
            else:
                durable = int(value)
        time.sleep(0.03)  # land somewhere inside the next chunk
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert child.returncode == -signal.SIGKILL and durable >= 25

    # The earlier episode is untouched and complete.
    assert hashlib.sha256(saved.read_bytes()).hexdigest() == digest
    assert len(read_episode(saved)) == 5
    partial = tmp_path / "ep1.mcap.partial"
    assert partial.exists() and not (tmp_path / "ep1.mcap").exists()
    with pytest.raises(EpisodeError, match="truncated"):
        read_episode(partial)

    (result,) = recover_folder(tmp_path)
    assert result.recovered == tmp_path / "ep1.mcap" and result.frames >= durable
    ep = read_episode(result.recovered)
    assert ep.meta.recovered and ep.meta.id == "ep1" and ep.meta.success is None and len(ep) == result.frames
    assert ep.actions.shape == (result.frames, 7) and ep.images["wrist"].shape[0] == result.frames
    assert not partial.exists() and result.quarantined == tmp_path / "quarantine" / "ep1.mcap.partial"
    assert result.quarantined.exists() and "recovered" in Path(f"{result.quarantined}.reason.txt").read_text()
    assert recover_folder(tmp_path) == []  # nothing left to do; quarantine is not scanned


def snapshot_partial(writer: EpisodeWriter, folder: Path, keep: int | None = None) -> Path:
    """The bytes a crash would leave on disk right now, or only the first ``keep`` of them (a torn tail)."""
    folder.mkdir(exist_ok=True)
    data = writer.partial_path.read_bytes()
    out = folder / writer.partial_path.name
    out.write_bytes(data[:keep])
    return out


def test_recovery_keeps_complete_frames_before_a_torn_chunk(tmp_path, frames):
    meta = make_meta(annotation="no_action", embodiment="hand", instruction="lift the blue block")
    with EpisodeWriter(tmp_path, meta) as w:
        for obs, _ in frames[:6]:
            w.add_frame(obs)
        w.flush()
        first = w.partial_path.stat().st_size
        for obs, _ in frames[6:]:
            w.add_frame(obs)
        w.flush()
        second = w.partial_path.stat().st_size
        crashed = snapshot_partial(w, tmp_path / "crash", keep=(first + second) // 2)  # second chunk torn
        w.discard()
    assert not w.partial_path.exists()
    result = recover_partial(crashed)
    assert result.frames == 6 and "truncated" in result.reason
    ep = read_episode(result.recovered)
    assert ep.meta == meta.with_(recovered=True) and ep.actions is None
    want = np.stack([o.images["static"] for o, _ in frames[:6]])
    assert psnr(ep.images["static"], want) > 28


def test_unrecoverable_partials_go_to_quarantine_with_a_reason(tmp_path, frames):
    crash = tmp_path / "crash"
    with EpisodeWriter(tmp_path, make_meta()) as w:
        empty = snapshot_partial(w, crash)  # metadata only, no frames yet
        start = w.partial_path.stat().st_size
        w.add_frame(*frames[0])
        w.add_frame(*frames[1])
        w.flush()
        torn = snapshot_partial(w, crash / "torn", keep=(start + w.partial_path.stat().st_size) // 2)
        # A live writer's partial is never touched by the folder scan.
        assert recover_folder(tmp_path) == [] and w.partial_path.exists()
        with pytest.raises(EpisodeError, match="live writer"):
            recover_partial(w.partial_path)
        w.discard()
    foreign = crash / "foreign.mcap.partial"
    foreign.write_bytes(b"definitely not mcap" * 10)
    for path, reason in ((empty, "no complete frame"), (torn, "no complete frame"), (foreign, "bad magic")):
        result = recover_partial(path)
        assert result.recovered is None and reason in result.reason and not path.exists()
        assert result.quarantined.parent.name == "quarantine" and result.quarantined.exists()
        assert reason in Path(f"{result.quarantined}.reason.txt").read_text()
        assert not list(path.parent.glob("*.mcap"))


def test_context_manager_keeps_partial_on_exception(tmp_path, frames):
    meta = make_meta()
    with pytest.raises(RuntimeError, match="operator"), EpisodeWriter(tmp_path, meta) as w:
        w.add_frame(*frames[0])
        w.add_frame(*frames[1])
        raise RuntimeError("operator pulled the plug")
    (result,) = recover_folder(tmp_path)
    assert result.frames == 2 and read_episode(result.recovered).meta.recovered
    with pytest.raises(FileExistsError):
        EpisodeWriter(tmp_path, meta)


def test_episodes_package_does_not_import_torch():
    code = "import sys, grmg.episodes; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(REPO)}).returncode == 0
