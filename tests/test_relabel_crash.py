"""A relabel killed with SIGKILL leaves the old file or the new one, complete, and the next open of
the folder clears the dead copy. A real subprocess relabels a large episode over and over; the test
watches the copy grow on disk and kills the process (a) half-way through writing the copy and (b)
once the copy is complete but not yet renamed (while it is being checked)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from test_folder import messages

from grmg.episodes import EpisodeMeta, EpisodeWriter, list_episodes, open_folder, read_episode, relabel
from grmg.sim.env import Observation

REPO = Path(__file__).resolve().parents[1]
LABELS = ("close the drawer now", "slide the door right")  # equal length: both copies have the same size

CHILD = textwrap.dedent(
    """
    import sys
    from grmg.episodes import relabel
    folder, labels = sys.argv[1], sys.argv[2:]
    k = 0
    while True:  # relabel until killed
        relabel(folder, "big", labels[k % len(labels)])
        k += 1
    """
)


def big_episode(folder: Path, frames: int = 240) -> Path:
    """Noise images barely compress, so the file is several MB and a copy takes a while to write."""
    rng = np.random.default_rng(0)
    meta = EpisodeMeta(
        id="big",
        annotation="full",
        instruction="open the drawer",
        task="open_drawer",
        embodiment="arm",
        source="teleop",
        control_hz=10.0,
    )
    with EpisodeWriter(folder, meta) as w:
        for i in range(frames):
            images = {cam: rng.integers(0, 256, (128, 128, 3), dtype=np.uint8) for cam in ("static", "wrist")}
            obs = Observation(images, rng.normal(size=3), np.array([1.0, 0, 0, 0]), 0.04, rng.normal(size=7))
            w.add_frame(obs, [0.01 * i, 0, 0, 0, 0, 0, 1])
        return w.save(success=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The episode, its messages, and the exact size of a relabelled copy (measured by relabelling a twin)."""
    folder = tmp_path_factory.mktemp("reference")
    path = big_episode(folder)
    original = (path.read_bytes(), messages(path))
    relabel(folder, "big", LABELS[0])
    return original, path.stat().st_size


def kill_when(folder: Path, condition) -> Path:
    """Start the relabelling child, SIGKILL it as soon as ``condition(size of the copy)`` holds."""
    copy = folder / "big.mcap.relabel"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(folder), *LABELS], env=env, cwd=REPO)
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            try:
                if condition(copy.stat().st_size):
                    break
            except FileNotFoundError:
                pass
            assert child.poll() is None, f"relabel child died on its own with {child.returncode}"
            time.sleep(0.0005)
        else:
            pytest.fail("never saw the relabel copy reach the size to kill at")
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert child.returncode == -signal.SIGKILL
    return copy


@pytest.mark.parametrize("moment", ["half-written copy", "complete copy, not yet renamed"])
def test_sigkill_during_relabel_loses_nothing(tmp_path, reference, moment):
    (original_bytes, original_messages), final_size = reference
    path = tmp_path / "big.mcap"
    path.write_bytes(original_bytes)
    if moment == "half-written copy":
        copy = kill_when(tmp_path, lambda size: final_size // 3 <= size <= 2 * final_size // 3)
        assert copy.stat().st_size < final_size
    else:
        copy = kill_when(tmp_path, lambda size: size == final_size)
        assert read_episode(copy).meta.instruction in LABELS  # the copy was whole: the kill came before the rename

    # The episode under its real name is complete, holds a label from before or after some relabel,
    # and every message is byte-identical to the recording.
    episode = read_episode(path)
    assert episode.meta.instruction in ("open the drawer", *LABELS) and len(episode) == 240
    assert messages(path) == original_messages
    before = path.read_bytes()

    # Listing never shows the copy; opening the folder removes it (the original is intact) and keeps the file.
    assert [e.id for e in list_episodes(tmp_path, recover=False)] == ["big"]
    assert open_folder(tmp_path) == ["removed big.mcap.relabel: a relabel was interrupted; big.mcap is unchanged"]
    assert not copy.exists() and path.read_bytes() == before
    (entry,) = list_episodes(tmp_path)
    assert entry.ok and entry.frames == 240

    # And the folder is fully usable again.
    assert relabel(tmp_path, "big", None).annotation == "no_text" and messages(path) == original_messages
