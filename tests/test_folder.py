"""The recordings folder: listing and verifying a folder full of good, corrupt and foreign files, path
escapes, label validation, relabelling (byte-identical messages), trash and restore."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from test_episodes import forge, make_meta, sim_frames, write

from grmg.episodes import (
    EpisodeError,
    EpisodeWriter,
    episode_path,
    list_episodes,
    list_trash,
    open_folder,
    read_episode,
    relabel,
    restore,
    trash,
    validate_label,
    verify_folder,
)
from grmg.episodes.channels import required_topics


@pytest.fixture(scope="module")
def frames():
    return sim_frames(n=8)


def messages(path: Path) -> dict[str, list[tuple[int, int, int, bytes]]]:
    """Every message of every channel as the plain mcap reader sees it: (log, publish, sequence, data)."""
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        for _, channel, msg in make_reader(fh).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((msg.log_time, msg.publish_time, msg.sequence, msg.data))
    return out


def snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    files = (p for p in folder.rglob("*") if p.is_file())
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns) for p in files}


def foreign_mcap(path: Path) -> Path:
    """A valid MCAP file from some other program: a channel, messages, no episode metadata."""
    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start()
        schema = writer.register_schema("other.Thing", "jsonschema", b"{}")
        channel = writer.register_channel("/other", "json", schema)
        for i in range(3):
            writer.add_message(channel, i, b"{}", i)
        writer.finish()
    return path


@pytest.fixture
def messy_folder(tmp_path, frames):
    """Three good episodes and one file of every kind of trouble verify must name."""
    good = {
        "full": write(tmp_path, make_meta(id="a-full"), frames),
        "no_text": write(tmp_path, make_meta(id="b-play", annotation="no_text", instruction="", source="play"), frames),
        "no_action": write(
            tmp_path, make_meta(id="c-hand", annotation="no_action", embodiment="hand"), frames, with_actions=False
        ),
    }
    data = good["full"].read_bytes()
    (tmp_path / "d-truncated.mcap").write_bytes(data[: len(data) // 2])
    (tmp_path / "e-random.mcap").write_bytes(np.random.default_rng(1).bytes(3000))
    (tmp_path / "f-notes.mcap").write_text("my notes, not an episode\n")
    foreign_mcap(tmp_path / "g-foreign.mcap")
    meta = make_meta(id="h-v2")
    topics = required_topics(meta)
    forge(tmp_path / "h-v2.mcap", {**meta.to_record(), "schema_version": "2"}, frames[:3], topics)
    meta = make_meta(id="i-nowrist")
    forge(tmp_path / "i-nowrist.mcap", meta.to_record(), frames[:3], tuple(t for t in topics if t != "/camera/wrist"))
    meta = make_meta(id="j-short")
    forge(tmp_path / "j-short.mcap", meta.to_record(), frames[:3], topics, drop_last_of="/action")
    (tmp_path / "k-folder.mcap").mkdir()
    shutil.copy(good["full"], tmp_path / "l-renamed.mcap")
    (tmp_path / "README.txt").write_text("not listed at all")
    return tmp_path, good


EXPECTED_ERRORS = {
    "d-truncated": "truncated",
    "e-random": "bad magic",
    "f-notes": "bad magic",
    "g-foreign": "no 'episode' metadata record",
    "h-v2": "schema_version",
    "i-nowrist": "missing channel /camera/wrist",
    "j-short": "frame count mismatch",
    "k-folder": "not a regular file",
    "l-renamed": "metadata says 'a-full'",
}


def test_list_reports_every_bad_file_and_never_raises(messy_folder):
    folder, good = messy_folder
    entries = list_episodes(folder)
    assert [e.id for e in entries] == sorted(["a-full", "b-play", "c-hand", *EXPECTED_ERRORS])
    by_id = {e.id: e for e in entries}
    for name, path in good.items():
        entry = by_id[path.stem]
        assert entry.ok and entry.meta.annotation == name and entry.path == path
        assert entry.frames == 8 and entry.duration_s == pytest.approx(0.8)
    for entry_id, error in EXPECTED_ERRORS.items():
        assert error in by_id[entry_id].error, (entry_id, by_id[entry_id].error)
    assert by_id["d-truncated"].meta is None and by_id["j-short"].meta is not None


def test_verify_names_every_bad_file_and_modifies_nothing(messy_folder, frames):
    folder, good = messy_folder
    with EpisodeWriter(folder, make_meta(id="m-crashed")) as w:  # a recorder killed after two frames
        w.add_frame(*frames[0])
        w.add_frame(*frames[1])
        w.flush()
        crashed = w.partial_path.read_bytes()
        w.discard()
    (folder / "m-crashed.mcap.partial").write_bytes(crashed)
    (folder / "a-full.mcap.relabel").write_bytes(b"half a copy")
    before = snapshot(folder)
    entries = verify_folder(folder)
    assert snapshot(folder) == before, "verify must not touch a single byte or mtime"
    by_id = {(e.id, e.path.name): e for e in entries}
    errors = {key[0]: e.error for key, e in by_id.items() if e.error}
    assert {k for k in errors if k != "a-full"} == {*EXPECTED_ERRORS, "m-crashed"}
    for entry_id, error in EXPECTED_ERRORS.items():
        assert error in errors[entry_id], (entry_id, errors[entry_id])
    assert "unfinished recording" in by_id[("m-crashed", "m-crashed.mcap.partial")].error
    assert "interrupted relabel" in by_id[("a-full", "a-full.mcap.relabel")].error
    for path in good.values():
        entry = by_id[(path.stem, path.name)]
        assert entry.ok and entry.frames == 8 and entry.duration_s == pytest.approx(0.8)
    # Opening the folder (list) resolves both traces: the partial is recovered, the dead copy removed.
    notes = open_folder(folder)
    assert len(notes) == 2 and not (folder / "a-full.mcap.relabel").exists()
    entry = next(e for e in list_episodes(folder) if e.id == "m-crashed")
    assert entry.ok and entry.meta.recovered and entry.frames == 2
    assert snapshot(folder)["a-full.mcap"] == before["a-full.mcap"]


@pytest.mark.parametrize("bad_id", ["../x", "/etc/passwd", "a/b", "..", "", "x\\y", ".hidden", 7])
def test_ids_that_leave_the_folder_are_refused(tmp_path, bad_id):
    with pytest.raises(ValueError, match="id") as info:
        episode_path(tmp_path, bad_id)
    assert repr(bad_id) in str(info.value)
    for op in (trash, restore):
        with pytest.raises(ValueError, match="id"):
            op(tmp_path, bad_id)
    with pytest.raises(ValueError, match="id"):
        relabel(tmp_path, bad_id, "open the drawer")


def test_symlink_escape_is_refused(tmp_path, frames):
    outside = write(tmp_path / "elsewhere", make_meta(id="secret"), frames[:2])
    folder = tmp_path / "recordings"
    folder.mkdir()
    (folder / "evil.mcap").symlink_to(outside)
    before = outside.read_bytes()
    for op, args in ((relabel, ("evil", "x")), (trash, ("evil",)), (episode_path, ("evil",))):
        with pytest.raises(ValueError, match=r"'evil'.*outside"):
            op(folder, *args)
    assert outside.read_bytes() == before and not (folder / "trash").exists()
    (entry,) = list_episodes(folder)
    assert "outside the folder" in entry.error
    assert episode_path(folder, "fine") == folder / "fine.mcap"


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ("", "empty"),
        ("   \t ", "empty"),
        ("a" * 501, "at most 500"),
        ("open\nthe drawer", "control"),
        ("open\x00drawer", "control"),
        ("open\x7fdrawer", "control"),
        ("open\x1b[31mdrawer", "control"),
        ("open\u2028drawer", "control"),
        ("open \ud800 drawer", "UTF-8"),
        (None, "string"),
        (42, "string"),
        (b"open the drawer", "string"),
    ],
)
def test_bad_labels_are_refused_naming_the_problem(value, match):
    with pytest.raises(ValueError, match=match) as info:
        validate_label(value)
    assert ("got 501" if value == "a" * 501 else repr(value)) in str(info.value)


def test_good_labels_are_trimmed():
    assert validate_label("  open the drawer \n") == "open the drawer"
    assert validate_label("x" * 500) == "x" * 500
    assert validate_label(" öffne die Schublade 🚪 ") == "öffne die Schublade 🚪"


def test_relabel_round_trip_keeps_every_message_byte_identical(tmp_path, frames):
    path = write(tmp_path, make_meta(id="ep"), frames)
    original_meta, original = read_episode(path).meta, messages(path)
    assert set(original) == {"/camera/static", "/camera/wrist", "/ee_pose", "/state", "/action"}

    cleared = relabel(tmp_path, "ep", None)
    assert cleared == original_meta.with_(annotation="no_text", instruction="")
    assert read_episode(path).meta == cleared and messages(path) == original
    assert relabel(tmp_path, "ep", None) == cleared  # already unlabelled: nothing to do

    labelled = relabel(tmp_path, "ep", "  pull the drawer open  ")
    assert labelled == original_meta.with_(instruction="pull the drawer open")
    assert labelled.task == original_meta.task == "open_drawer"  # the task is what the episode does
    assert messages(path) == original
    (entry,) = list_episodes(tmp_path)
    assert entry.meta == labelled and entry.frames == len(frames)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep.mcap"]  # no copy left behind

    with pytest.raises(ValueError, match="at most 500"):
        relabel(tmp_path, "ep", "y" * 600)
    with pytest.raises(FileNotFoundError, match="'nope'"):
        relabel(tmp_path, "nope", "x")
    assert read_episode(path).meta == labelled and sorted(p.name for p in tmp_path.iterdir()) == ["ep.mcap"]


def test_no_action_episode_can_be_relabelled_but_not_cleared(tmp_path, frames):
    meta = make_meta(id="hand", annotation="no_action", embodiment="hand", instruction="lift the red block")
    path = write(tmp_path, meta, frames, with_actions=False, success=None)
    original = messages(path)
    before = path.read_bytes()
    with pytest.raises(ValueError, match=r"'hand' is 'no_action'.*cannot be cleared"):
        relabel(tmp_path, "hand", None)
    assert path.read_bytes() == before
    new = relabel(tmp_path, "hand", "raise the red block")
    assert new == meta.with_(instruction="raise the red block") and new.annotation == "no_action"
    assert messages(path) == original and read_episode(path).actions is None


def test_relabel_refuses_a_damaged_file_and_leaves_it_alone(tmp_path, frames):
    path = write(tmp_path, make_meta(id="ep"), frames)
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0xFF  # a flipped byte inside a chunk: its CRC no longer matches
    path.write_bytes(bytes(data))
    with pytest.raises(EpisodeError, match=r"ep\.mcap"):
        relabel(tmp_path, "ep", "something else")
    assert path.read_bytes() == bytes(data) and sorted(p.name for p in tmp_path.iterdir()) == ["ep.mcap"]


def test_leftover_relabel_copies_are_cleaned_on_open_and_never_listed(tmp_path, frames):
    path = write(tmp_path, make_meta(id="ep"), frames)
    before = path.read_bytes()
    # A copy that was complete but never renamed (killed between fsync and rename): the original wins.
    done = write(tmp_path / "other", make_meta(id="ep", instruction="something else"), frames)
    shutil.copy(done, tmp_path / "ep.mcap.relabel")
    # A copy whose original is gone: it may be the only one, so it is quarantined, not deleted.
    shutil.copy(done, tmp_path / "gone.mcap.relabel")
    assert [e.id for e in list_episodes(tmp_path, recover=False)] == ["ep"]
    notes = open_folder(tmp_path)
    assert any("removed ep.mcap.relabel" in n for n in notes) and any("quarantined gone" in n for n in notes)
    assert path.read_bytes() == before and not list(tmp_path.glob("*.relabel"))
    kept = tmp_path / "quarantine" / "gone.mcap.relabel"
    assert kept.read_bytes() == done.read_bytes() and "only copy" in Path(f"{kept}.reason.txt").read_text()
    assert [e.id for e in list_episodes(tmp_path)] == ["ep"]


def test_trash_and_restore(tmp_path, frames):
    path = write(tmp_path, make_meta(id="ep"), frames)
    keep = write(tmp_path, make_meta(id="keep"), frames[:2])
    data = path.read_bytes()
    trashed = trash(tmp_path, "ep")
    assert trashed == tmp_path / "trash" / "ep.mcap" and trashed.read_bytes() == data and not path.exists()
    assert [e.id for e in list_episodes(tmp_path)] == ["keep"]
    assert [(e.id, e.frames) for e in list_trash(tmp_path)] == [("ep", 8)]
    with pytest.raises(FileNotFoundError, match="'ep'"):
        trash(tmp_path, "ep")
    assert restore(tmp_path, "ep") == path and path.read_bytes() == data and list_trash(tmp_path) == []
    with pytest.raises(FileNotFoundError, match="'ep' in the trash"):
        restore(tmp_path, "ep")

    # Never overwrites: a different file already in the trash under that name stays, and so does ours.
    shutil.copy(keep, tmp_path / "trash" / "ep.mcap")
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        trash(tmp_path, "ep")
    assert path.read_bytes() == data and (tmp_path / "trash" / "ep.mcap").read_bytes() == keep.read_bytes()
    # Same for restore onto an existing episode.
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        restore(tmp_path, "ep")

    # A move killed between link and unlink leaves one file under both names; the next trash finishes it.
    os.unlink(tmp_path / "trash" / "ep.mcap")
    os.link(path, tmp_path / "trash" / "ep.mcap")
    assert trash(tmp_path, "ep").read_bytes() == data and not path.exists()
