"""SIGTERM (systemd, docker stop, timeout) stops the workbench as Ctrl+C does: a real `grmg workbench`
process, a recording started by a scripted tab over viser's websocket, then SIGTERM."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

from workbench_helpers import wait_for
from wsclient import ScriptedTab

from grmg.episodes import list_episodes, read_episode

REPO = Path(__file__).resolve().parents[1]


def test_sigterm_mid_recording_saves_the_episode_as_interrupted(tmp_path):
    rec = tmp_path / "rec"
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "grmg.cli", "workbench", "--recordings", str(rec), "--port", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=REPO)
    try:
        lines: list[str] = []
        while not (match := re.search(r"open http://127\.0\.0\.1:(\d+) ", lines[-1] if lines else "")):
            line = proc.stdout.readline()
            assert line, f"grmg workbench ended early: {lines}"
            lines.append(line)
        tab = ScriptedTab(int(match.group(1)))
        try:
            tab.find("GuiButtonMessage", "Take control")  # sent once the workbench saw the tab: it has control
            tab.click(tab.find("GuiButtonMessage", "Record"))
            wait_for(lambda: list(rec.glob("*.mcap.partial")), "the recording to start", timeout_s=60)
            (partial,) = rec.glob("*.mcap.partial")
            start = partial.stat().st_size  # the metadata record
            wait_for(lambda: partial.stat().st_size > start, "recorded frames to reach the disk", timeout_s=60)
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(60) == 0
        finally:
            tab.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not list(rec.glob("*.mcap.partial")) and not (rec / "quarantine").exists()
    (entry,) = list_episodes(rec)
    episode = read_episode(entry.path)
    assert entry.id == partial.name.removesuffix(".mcap.partial") and episode.meta.interrupted
    assert len(episode) >= 1 and not episode.meta.recovered
