"""The workbench in process: a real viser server and real MuJoCo, driven by scripted tabs that speak
the browser's websocket protocol (clicks, typing, gizmo drags, uploads) with their own client ids.
Every episode is read back from its MCAP file."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import urllib.request

import cv2
import numpy as np
import pytest
from _signals import default_sigint
from test_episodes import make_meta, sim_frames, write
from workbench_helpers import controlling_tab, running_workbench, wait_for
from wsclient import ScriptedTab

from grmg.cli import main as cli_main
from grmg.episodes import list_episodes, read_episode, read_meta
from workbench.browser import details, option_label, table
from workbench.labels import suggestions
from workbench.server import PortInUseError, start_server


@pytest.fixture
def bench(tmp_path):
    with running_workbench(tmp_path / "recordings") as wb:
        yield wb


@pytest.fixture
def tab(bench):
    with controlling_tab(bench) as t:
        yield t


def _drag_to(tab: ScriptedTab, bench, offset: np.ndarray, steps: int = 8) -> np.ndarray:
    """Drag the gizmo from its pose by ``offset`` in a few updates, as a browser would."""
    gizmo = bench.teleop.gizmo
    start, quat = np.array(gizmo.position), np.array(gizmo.wxyz)
    tab.drag(gizmo, start, quat, "start")
    for k in range(1, steps + 1):
        tab.drag(gizmo, start + offset * k / steps, quat)
    tab.drag(gizmo, start + offset, quat, "end")
    target = start + offset
    wait_for(lambda: np.allclose(bench.session.target[0], target), "the gizmo's target to arrive")
    return target


def _record(tab: ScriptedTab, bench, frames: int, offset=(0.08, 0.05, -0.06)) -> np.ndarray:
    tab.click(bench.record.record)
    wait_for(lambda: bench.session.recorder.active, "recording to start")
    target = _drag_to(tab, bench, np.array(offset))
    wait_for(lambda: bench.session.recorder.frames >= frames, f"{frames} recorded frames")
    return target


def _episodes(bench) -> list:
    return sorted(bench.config.recordings.glob("*.mcap"))


def _notes(tab: ScriptedTab) -> list[dict]:
    return [m for m in list(tab.messages) if m["type"] == "NotificationShowMessage"]


def _saved(tab: ScriptedTab, bench) -> None:
    """Press Save and wait until the episode is on disk and listed by the browser."""
    tab.click(bench.record.save)
    wait_for(lambda: _episodes(bench) and _episodes(bench)[-1].stem in bench.browser.entries, "the saved episode")


def test_record_with_a_suggested_instruction_and_save(bench, tab):
    phrase = suggestions()[0]
    tab.set_value(bench.record.suggest, phrase)
    wait_for(lambda: bench.record.instruction.value == phrase, "the suggestion to fill the instruction")
    wait_for(lambda: tab.gui_value(bench.record.instruction, "value") == phrase, "the tab to be shown it too")
    target = _record(tab, bench, frames=30)
    assert "REC" in bench.record.counter.content
    _saved(tab, bench)
    (path,) = _episodes(bench)
    ep = read_episode(path)
    assert ep.meta.annotation == "full" and ep.meta.instruction == phrase
    assert ep.meta.task == "open_drawer" and isinstance(ep.meta.success, bool)
    assert ep.meta.source == "teleop" and ep.meta.embodiment == "arm" and ep.meta.seed == 5
    assert len(ep) >= 30 and ep.actions.shape == (len(ep), 7)
    assert set(np.diff(ep.timestamps_ns)) == {100_000_000}  # one frame per 10 Hz control step
    # The arm followed the gizmo: the last recorded EE position is at the dragged-to target.
    assert np.linalg.norm(ep.states[-1, :3] - target) < 0.01
    assert np.linalg.norm(ep.states[0, :3] - target) > 0.08
    # The episode table shows the full id and the length, neither of them wrapped.
    row = f'| <span style="white-space: nowrap">{ep.meta.id}</span> | full | {phrase} | '
    row += f'<span style="white-space: nowrap">{len(ep)} fr, {len(ep) / 10:.1f} s</span> |'
    assert ep.meta.id in bench.status.text and row in bench.browser.list.content
    wait_for(lambda: row in tab.gui_value(bench.browser.list, "_markdown"), "the tab's episode list")


def test_no_text_checkbox_then_discard(bench, tab):
    tab.set_value(bench.record.instruction, "stack the blocks")
    tab.set_value(bench.record.no_text, True)
    wait_for(lambda: bench.record.no_text.value, "the checkbox")
    _record(tab, bench, frames=10)
    _saved(tab, bench)
    meta = read_meta(_episodes(bench)[0])
    assert meta.annotation == "no_text" and meta.instruction == "" and meta.task == "" and meta.success is None
    _record(tab, bench, frames=5)
    tab.click(bench.record.discard)
    wait_for(lambda: "discarded" in bench.status.text, "the discard")
    assert len(_episodes(bench)) == 1 and not bench.session.recorder.active
    assert not list(bench.config.recordings.glob("*.partial"))


def test_browse_replay_relabel_delete_restore(bench, tab):
    _record(tab, bench, frames=15, offset=(0.0, 0.1, -0.05))
    _saved(tab, bench)
    path = _episodes(bench)[0]
    ep = read_episode(path)
    entry = bench.browser.entries[ep.meta.id]
    tab.set_value(bench.browser.choice, option_label(entry))
    wait_for(lambda: bench.player.active and not bench.teleop.gizmo.visible, "the replay to load")
    assert bench.session.paused
    seed = bench.session.seed
    tab.click(bench.teleop.reset)  # refused while a replay shows
    wait_for(lambda: any("replaying" in m["props"]["body"] for m in _notes(tab)), "the refusal")
    assert bench.session.seed == seed
    hand = bench.session.env.model.body("hand").id
    last = len(ep) - 1
    seen = {}
    for frame in (0, last):
        tab.set_value(bench.browser.timeline, frame)
        wait_for(lambda f=frame: bench.player.frame == f, f"frame {frame}")
        assert np.array_equal(bench.cameras.images["static"].image, ep.images["static"][frame])
        assert np.array_equal(bench.cameras.images["wrist"].image, ep.images["wrist"][frame])
        seen[frame] = bench.mirror.pushed_position(hand)
    # The 3D view posed the arm from the recorded state: the hand moved with the recorded EE.
    np.testing.assert_allclose(seen[last] - seen[0], ep.states[last, :3] - ep.states[0, :3], atol=0.01)
    assert np.linalg.norm(seen[last] - seen[0]) > 0.05
    tab.click(bench.browser.play)  # at the last frame: plays again from the first
    wait_for(lambda: bench.player.frame < last, "the replay to rewind")
    wait_for(lambda: bench.browser.timeline.value == last and not bench.player.playing, "the replay to play to the end")

    tab.set_value(bench.curation.new_label, "push the red block to the left")
    wait_for(lambda: bench.curation.new_label.value == "push the red block to the left", "the typed label")
    tab.click(bench.curation.relabel)
    wait_for(lambda: "Relabelled" in bench.status.text, "the relabel")
    assert read_meta(path).instruction == "push the red block to the left" and read_meta(path).annotation == "full"
    assert bench.player.active and bench.browser.selected.meta.instruction == "push the red block to the left"
    tab.click(bench.curation.clear)
    wait_for(lambda: "Cleared" in bench.status.text, "the cleared label")
    assert read_meta(path).annotation == "no_text" and read_meta(path).instruction == ""
    assert len(read_episode(path)) == len(ep)  # frames untouched by relabelling

    tab.click(bench.curation.delete)
    wait_for(lambda: "Moved" in bench.status.text, "the delete")
    assert not path.exists() and (path.parent / "trash" / path.name).is_file()
    assert not bench.player.active and not bench.session.paused  # back to the live scene
    assert bench.curation.trashed.value == ep.meta.id
    tab.click(bench.curation.restore)
    wait_for(lambda: "Restored" in bench.status.text, "the restore")
    assert path.is_file() and ep.meta.id in bench.browser.entries


def test_watchers_are_refused_and_a_closed_controller_leaves_an_interrupted_episode(bench, tab):
    watcher = ScriptedTab(bench.server, keep_messages=True)
    wait_for(lambda: watcher.client_id in bench.arbiter._panels, "the watcher's panel")
    own_panel = bench.arbiter._panels[watcher.client_id][0]
    wait_for(lambda: "Watching" in str(watcher.gui_value(own_panel, "_markdown")), "the watcher's view")
    watcher.click(bench.record.record)
    watcher.set_value(bench.record.instruction, "hijack")
    target_before = bench.session.target[0].copy()
    gizmo = bench.teleop.gizmo

    def gizmo_moves() -> int:
        return sum(m["type"] == "SetPositionMessage" and m["name"] == gizmo.name for m in list(watcher.messages))

    seen = gizmo_moves()
    watcher.drag(gizmo, target_before + [0.1, 0, 0], gizmo.wxyz)
    wait_for(lambda: gizmo_moves() > seen, "the server to put the watcher's gizmo back")
    # The watcher is not echoed its own edit; the update it gets is the server putting the value back.
    wait_for(lambda: {"value": ""} in watcher.gui_updates(bench.record.instruction), "the watcher's edit undone")
    wait_for(lambda: np.allclose(gizmo.position, target_before), "the watcher's drag to be undone")
    assert not bench.session.recorder.active and bench.record.instruction.value == ""
    np.testing.assert_array_equal(bench.session.target[0], target_before)

    _record(tab, bench, frames=8)
    watcher.click(bench.arbiter._panels[watcher.client_id][1])  # Take control
    wait_for(lambda: bench.arbiter.holder == watcher.client_id, "the watcher to take control")
    watcher.close()  # the controlling tab closes mid-recording
    wait_for(lambda: _episodes(bench), "the interrupted episode")
    meta = read_meta(_episodes(bench)[0])
    assert meta.interrupted and meta.annotation == "no_text"
    assert len(read_episode(_episodes(bench)[0])) >= 8
    assert bench.arbiter.holder is None

    late = ScriptedTab(bench.server, keep_messages=True)  # a new tab sees the current state
    wait_for(lambda: bench.arbiter.holder == late.client_id, "the new tab to get control")
    wait_for(lambda: "interrupted" in str(late.gui_value(bench.status.handle, "_markdown")), "the status line")
    assert meta.id in late.gui_value(bench.browser.list, "_markdown")
    late.close()


def test_stopping_the_server_mid_recording_saves_an_interrupted_episode(bench, tab):
    tab.set_value(bench.record.instruction, "turn on the light")
    wait_for(lambda: bench.record.instruction.value == "turn on the light", "the typed instruction")
    _record(tab, bench, frames=5)
    bench.stop()
    (path,) = _episodes(bench)
    meta = read_meta(path)
    assert meta.interrupted and meta.instruction == "turn on the light" and meta.task == "turn_on_light"
    assert not list(bench.config.recordings.glob("*.partial"))


def test_shutting_down_with_tabs_open_leaves_their_removed_panels_alone(bench, tab):
    """The server's stop removes every tab's panel, then reports the tabs gone; the holder's
    departure used to refresh the other tabs' (removed) panels and raise in viser's thread."""
    watcher = ScriptedTab(bench.server)
    wait_for(lambda: watcher.client_id in bench.arbiter._panels, "the watcher's panel")
    holder = bench.server.get_clients()[bench.arbiter.holder]
    panels = list(bench.arbiter._panels.values())
    left: list[int] = []
    bench.arbiter.holder_left.append(left.append)
    bench.arbiter.close()
    for text, button in panels:  # what the server's stop does to them
        text.remove()
        button.remove()
    with pytest.raises(RuntimeError, match="removed"):
        panels[-1][0].content = "still there?"  # the failure the arbiter now avoids
    bench.arbiter._disconnect(holder)
    assert left == [] and bench.arbiter._panels == {}
    watcher.close()


def test_the_holder_leaving_with_another_tab_leaves_that_tabs_removed_panel_alone(bench, tab):
    """Two tabs closing together: viser removes the watcher's panel, then the holder's departure
    refreshes the panels before the watcher's own departure arrives (run_all's load run saw it raise)."""
    watcher = ScriptedTab(bench.server)
    wait_for(lambda: watcher.client_id in bench.arbiter._panels, "the watcher's panel")
    holder = bench.server.get_clients()[bench.arbiter.holder]
    text, button = bench.arbiter._panels[watcher.client_id]
    text.remove()
    button.remove()
    bench.arbiter._disconnect(holder)  # raised "Cannot assign to 'content' on a removed GuiMarkdownHandle"
    assert bench.arbiter.holder is None and watcher.client_id in bench.arbiter._panels
    watcher.close()
    wait_for(lambda: watcher.client_id not in bench.arbiter._panels, "the watcher's own departure")


def test_the_tab_closing_while_the_server_stops_saves_the_episode_once(bench, tab):
    """The tab's departure and the shutdown both save a running recording as interrupted; when they
    race, one saves it and the other finds nothing to do (CI once saw the loser raise)."""
    _record(tab, bench, frames=5)
    start = threading.Barrier(4)
    errors: list[BaseException] = []

    def save() -> None:
        start.wait()
        try:
            bench.record.finish_interrupted()
        except BaseException as error:  # collected and asserted below
            errors.append(error)

    threads = [threading.Thread(target=save) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    (path,) = _episodes(bench)
    assert read_meta(path).interrupted and not list(bench.config.recordings.glob("*.partial"))


def test_variant_reset_and_gripper(bench, tab):
    seed = bench.session.seed
    tab.click(bench.teleop.reset)
    wait_for(lambda: bench.session.seed != seed, "a new seed")
    tab.click(bench.teleop.gripper)
    wait_for(lambda: bench.session.gripper == 0.0, "the gripper to close")
    assert bench.teleop.gripper.label == "Open gripper"
    tab.set_value(bench.teleop.variant, "C")
    wait_for(lambda: bench.session.variant == "C", "variant C")
    wait_for(lambda: "Variant C" in bench.teleop.seed.content, "the scene of variant C")
    assert bench.mirror.model is bench.session.env.model and bench.teleop.gizmo is not None
    tab.click(bench.record.record)
    wait_for(lambda: bench.session.recorder.active, "recording")
    tab.set_value(bench.teleop.variant, "B")  # refused while recording, and put back
    wait_for(lambda: tab.gui_value(bench.teleop.variant, "value") == "C", "the variant to stay C")
    assert bench.session.variant == "C"


def test_upload_video_becomes_a_no_action_episode(bench, tab, tmp_path):
    video = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (160, 120))
    for i in range(12):
        writer.write(np.full((120, 160, 3), 20 * i, np.uint8))
    writer.release()
    tab.keep_messages = True
    tab.upload(bench.upload.button, "my clip.mp4", video.read_bytes())  # no instruction yet: refused
    # Wait for the refusal's notification before typing: the upload is handled on another thread.
    wait_for(lambda: any("instruction first" in str(m) for m in tab.messages), "the refusal")
    tab.set_value(bench.upload.text, "open the drawer")
    wait_for(lambda: bench.upload.text.value == "open the drawer", "the video instruction")
    assert not _episodes(bench)
    tab.upload(bench.upload.button, "my clip.mp4", video.read_bytes())
    wait_for(lambda: _episodes(bench), "the imported episode")
    ep = read_episode(_episodes(bench)[0])
    assert ep.meta.annotation == "no_action" and ep.meta.embodiment == "video" and ep.meta.source == "import"
    assert ep.meta.instruction == "open the drawer" and ep.meta.task == "open_drawer"
    assert len(ep) == 12 and ep.actions is None and ep.images["static"].shape[1:] == (128, 128, 3)


def test_upload_names_never_become_server_paths(bench, tab, tmp_path):
    """An upload's name comes from the browser: ``..``, separators and control characters must not
    reach the filesystem as a path, and no notification shows the server's temporary file."""
    tab.keep_messages = True
    tab.set_value(bench.upload.text, "wave")
    wait_for(lambda: bench.upload.text.value == "wave", "the video instruction")
    cases = [("..", "'..' is not a supported video"), ("../../evil.mp4", "'../../evil.mp4': OpenCV cannot open")]
    for k, (name, expected) in enumerate(cases, start=1):
        tab.upload(bench.upload.button, name, b"not a video at all")
        wait_for(lambda k=k: len(_notes(tab)) >= k, f"the refusal of {name!r}")
        body = _notes(tab)[k - 1]["props"]["body"]
        assert expected in body and "grmg-upload-" not in body, body
    assert not _episodes(bench) and not (tmp_path / "evil.mp4").exists()
    assert sorted(p.name for p in bench.config.recordings.iterdir()) == []


def test_texts_from_files_are_shown_literally_never_as_html(bench, tmp_path):
    """viser renders raw HTML in markdown unsanitised: an instruction or a file name must not become markup."""
    evil = "<img src=x onerror=alert(1)> | wave"
    write(bench.config.recordings, make_meta(id="ep-html", instruction=evil), sim_frames(n=2))
    (bench.config.recordings / "<svg onload=alert(1)>.mcap").write_bytes(b"junk")
    entries = list_episodes(bench.config.recordings)
    shown = table(entries) + details(entries[0]) + details(entries[1])
    assert "<img" not in shown and "<svg" not in shown
    assert "&lt;img src=x onerror=alert(1)&gt; \\| wave" in shown and "&lt;svg onload=alert(1)&gt;" in shown
    bench.status.say(f"Imported {evil!r}")
    assert "<img" not in bench.status.handle.content and bench.status.text == f"Imported {evil!r}"


def test_startup_errors_name_the_port_or_the_folder(tmp_path):
    not_a_folder = tmp_path / "recordings"
    not_a_folder.write_text("oops")
    with pytest.raises(SystemExit, match=f"recordings folder {not_a_folder} is a file"):
        cli_main(["workbench", "--port", "0", "--recordings", str(not_a_folder)])
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        with pytest.raises(PortInUseError, match=f"port {port} "):
            start_server("127.0.0.1", port)
        with pytest.raises(SystemExit, match=f"port {port} "):
            cli_main(["workbench", "--port", str(port), "--recordings", str(tmp_path)])


def test_grmg_workbench_serves_the_page_and_stops_on_ctrl_c(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "grmg.cli", "workbench", "--port", "0", "--recordings", str(tmp_path / "rec")]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, preexec_fn=default_sigint
    )
    try:
        lines: list[str] = []
        while not any("open http://" in line for line in lines):
            line = proc.stdout.readline()
            assert line, f"grmg workbench exited early: {''.join(lines)}"
            lines.append(line)
        url = next(line for line in lines if "open http://" in line).split("open ")[1].split()[0]
        with urllib.request.urlopen(url, timeout=30) as response:
            assert response.status == 200 and b"<html" in response.read().lower()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
        assert proc.returncode == 0, out
        assert (tmp_path / "rec").is_dir()
    finally:
        if proc.poll() is None:
            proc.kill()
