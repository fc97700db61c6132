"""`grmg data list | stats | verify | label | trash | restore | import-video` through `grmg.cli.main`: output,
exit codes, and one-line errors (never a traceback) for user mistakes."""

from __future__ import annotations

import json

import pytest
from test_episodes import make_meta, sim_frames, write
from test_video import png_claiming, write_video

from grmg.cli import main
from grmg.episodes import read_episode


@pytest.fixture(scope="module")
def frames():
    return sim_frames(n=6)


@pytest.fixture
def folder(tmp_path, frames):
    write(tmp_path, make_meta(id="ep-a", variant="B"), frames)
    write(tmp_path, make_meta(id="ep-b", annotation="no_text", instruction="", source="play"), frames, success=None)
    return tmp_path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def user_error(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    assert isinstance(info.value.code, str), "a user error ends with a message, not a bare exit status"
    return info.value.code


def test_list_text_and_json(capsys, folder):
    (folder / "junk.mcap").write_bytes(b"junk" * 10)
    code, out, _ = run(capsys, "data", "list", str(folder))
    lines = out.splitlines()
    assert code == 0 and len(lines) == 4
    a, b, junk, footer = lines
    assert a.split()[:5] == ["ep-a", "full", "open", "the", "drawer"]
    assert "6 frames" in a and "0.6s" in a and "variant B  arm    expert" in a and "success yes" in a
    assert "recovered no" in a
    assert b.split()[:3] == ["ep-b", "no_text", "—"] and "play" in b and "success ?" in b
    assert junk.startswith("junk") and "BAD: not an MCAP file (bad magic)" in junk
    assert footer == "2 episodes (1 full, 1 no_text, 0 no_action); 1 bad"

    code, out, _ = run(capsys, "data", "list", str(folder), "--json")
    rows = {row["id"]: row for row in json.loads(out)}
    assert rows["ep-a"]["meta"]["instruction"] == "open the drawer" and rows["ep-a"]["frames"] == 6
    assert rows["ep-b"]["meta"]["success"] is None and rows["junk"]["meta"] is None
    assert "bad magic" in rows["junk"]["error"]


def test_list_and_verify_escape_control_characters_in_names(capsys, folder):
    (folder / "evil\x1b]0;pwned\x07\tname\nx.mcap").write_bytes((folder / "ep-a.mcap").read_bytes())
    shown = r"evil\x1b]0;pwned\x07\tname\nx"  # what the terminal gets: one line, escapes spelled out
    _, out, _ = run(capsys, "data", "list", str(folder))
    lines = out.splitlines()
    assert len(lines) == 4 and not any(c in out for c in "\x1b\x07\t")
    (evil,) = [x for x in lines if x.startswith(shown + "  full ")]
    assert "BAD: file name says id" in evil
    assert lines[0].index(" full ") == evil.index(" full ")  # the columns line up
    _, out, _ = run(capsys, "data", "verify", str(folder))
    assert not any(c in out for c in "\x1b\x07\t") and f"BAD  {shown}.mcap: file name says id" in out


def test_stats_per_task_annotation_variant_embodiment_and_source(capsys, folder, tmp_path):
    code, out, _ = run(
        capsys, "data", "import-video", str(write_video(tmp_path / "clip.avi", "MJPG", n=4)), "--text", "wave",
        "--out", str(folder), "--fps", "8", "--quiet",
    )  # fmt: skip
    (folder / "junk.mcap").write_bytes(b"junk" * 10)
    code, out, _ = run(capsys, "data", "stats", str(folder), "--json")
    stats = json.loads(out)
    assert code == 0 and (stats["episodes"], stats["frames"], stats["bad"]) == (3, 16, 1)
    assert stats["duration_s"] == pytest.approx(0.6 + 0.6 + 0.5)
    by = stats["by"]
    assert by["task"] == {
        "open_drawer": {"episodes": 2, "frames": 12, "duration_s": pytest.approx(1.2)},
        "—": {"episodes": 1, "frames": 4, "duration_s": pytest.approx(0.5)},
    }
    assert {k: v["episodes"] for k, v in by["annotation"].items()} == {"full": 1, "no_action": 1, "no_text": 1}
    assert {k: v["frames"] for k, v in by["variant"].items()} == {"A": 6, "B": 6, "—": 4}
    assert {k: v["episodes"] for k, v in by["embodiment"].items()} == {"arm": 2, "video": 1}
    assert {k: v["episodes"] for k, v in by["source"].items()} == {"expert": 1, "import": 1, "play": 1}

    code, out, _ = run(capsys, "data", "stats", str(folder))
    lines = out.splitlines()
    assert code == 0 and lines[0].startswith("3 episodes, 16 frames, 1.7 s (0.0 min); 1 bad file not counted")
    assert lines[2].split() == ["task", "episodes", "frames", "duration"]
    assert lines[3].split() == ["open_drawer", "2", "12", "1.2", "s"]
    assert ["embodiment", "episodes", "frames", "duration"] in [x.split() for x in lines]
    assert str(folder / "nope") in user_error(capsys, "data", "stats", str(folder / "nope"))


def test_verify_exit_codes(capsys, folder):
    code, out, err = run(capsys, "data", "verify", str(folder))
    assert code == 0 and out.splitlines()[:2] == ["ok   ep-a.mcap", "ok   ep-b.mcap"] and "verify" in err
    assert run(capsys, "data", "verify", str(folder), "--quiet")[1:] == (out, "")  # the same, without the bar
    data = (folder / "ep-a.mcap").read_bytes()
    (folder / "ep-c.mcap").write_bytes(data[:-100])
    code, out, _ = run(capsys, "data", "verify", str(folder), "--json")
    assert code == 1
    (bad,) = [row for row in json.loads(out) if row["error"]]
    assert bad["id"] == "ep-c" and "truncated" in bad["error"]


def test_label_set_clear_and_errors(capsys, folder):
    code, out, _ = run(capsys, "data", "label", str(folder), "ep-b", "  lift the red block ")
    assert code == 0 and "annotation full" in out and "'lift the red block'" in out
    assert read_episode(folder / "ep-b.mcap").meta.instruction == "lift the red block"
    code, out, _ = run(capsys, "data", "label", str(folder), "ep-a", "--clear")
    assert code == 0 and "annotation no_text" in out
    assert read_episode(folder / "ep-a.mcap").meta.annotation == "no_text"

    assert "'../x'" in user_error(capsys, "data", "label", str(folder), "../x", "hello")
    assert "'nope'" in user_error(capsys, "data", "label", str(folder), "nope", "hello")
    assert "at most 500" in user_error(capsys, "data", "label", str(folder), "ep-a", "z" * 501)
    assert "control characters" in user_error(capsys, "data", "label", str(folder), "ep-a", "two\nlines")
    assert "--clear" in user_error(capsys, "data", "label", str(folder), "ep-a")
    assert "--clear" in user_error(capsys, "data", "label", str(folder), "ep-a", "text", "--clear")
    missing = folder / "no-such-folder"
    assert str(missing) in user_error(capsys, "data", "list", str(missing))


def test_trash_and_restore(capsys, folder):
    code, out, _ = run(capsys, "data", "trash", str(folder), "ep-a")
    assert code == 0 and str(folder / "trash" / "ep-a.mcap") in out
    code, out, _ = run(capsys, "data", "list", str(folder), "--trash")
    assert out.splitlines()[0].startswith("ep-a") and out.splitlines()[-1].startswith("1 episodes")
    assert "'ep-a'" in user_error(capsys, "data", "trash", str(folder), "ep-a")
    code, out, _ = run(capsys, "data", "restore", str(folder), "ep-a")
    assert code == 0 and (folder / "ep-a.mcap").exists()


def test_import_video(capsys, tmp_path):
    clip = write_video(tmp_path / "clip.avi", "MJPG", n=5)
    out_dir = tmp_path / "rec"
    code, out, _ = run(
        capsys, "data", "import-video", str(clip), "--text", "wave", "--out", str(out_dir), "--size", "48", "--quiet"
    )
    assert code == 0 and out.startswith("wrote ")
    ep = read_episode(out.split()[-1])
    assert ep.meta.annotation == "no_action" and ep.images["static"].shape == (5, 48, 48, 3)
    message = user_error(capsys, "data", "import-video", str(tmp_path / "nope.mp4"), "--text", "x", "--out", "o")
    assert "nope.mp4" in message
    (tmp_path / "bad.webm").write_bytes(b"\x1a\x45\xdf\xa3 not really webm")
    assert "bad.webm" in user_error(
        capsys, "data", "import-video", str(tmp_path / "bad.webm"), "--text", "x", "--out", str(out_dir)
    )
    bombs = tmp_path / "bombs"
    bombs.mkdir()
    png_claiming(bombs / "f0.png", 100000, 100000)
    message = user_error(capsys, "data", "import-video", str(bombs), "--text", "x", "--out", str(out_dir))
    assert message.startswith(f"grmg data import-video: {bombs / 'f0.png'}: claims 100000x100000 pixels")
    message = user_error(capsys, "data", "import-video", str(clip), "--text", "x", "--out", str(clip))
    assert message == f"grmg data import-video: {clip}: is a file, not a folder; episodes are written into a folder"
