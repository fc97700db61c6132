"""Opening and listing a recordings folder while another process records into it.

The writer is a real second process saving and discarding episodes as fast as it can; the test opens
the folder (what ``grmg data list`` and the workbench's episode table do) over and over meanwhile. A
live writer's ``.mcap.partial`` must never be touched: no exception, no quarantine note, and every
episode the writer saved is listed.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from grmg.episodes import list_episodes, open_folder, verify_folder

REPO = Path(__file__).resolve().parents[1]

WRITER = textwrap.dedent(
    """
    import sys
    from grmg.episodes import EpisodeMeta, EpisodeWriter, WriterConfig
    from grmg.sim.env import EnvConfig, TabletopEnv

    folder, count = sys.argv[1], int(sys.argv[2])
    obs = TabletopEnv(EnvConfig(render=True, image_size=32)).reset(seed=0)
    config = WriterConfig(flush_every_frames=1)  # as many fsynced states of the partial as possible
    for i in range(count):
        meta = EpisodeMeta(id=f"ep{i:03d}", annotation="no_text", embodiment="arm", source="play", control_hz=10.0)
        with EpisodeWriter(folder, meta, config) as w:
            for _ in range(3):
                w.add_frame(obs, [0.0, 0, 0, 0, 0, 0, 1])
            if i % 4 == 3:
                w.discard()
                print("DISCARDED", meta.id, flush=True)
            else:
                w.save(success=True)
                print("SAVED", meta.id, flush=True)
    """
)


def test_listing_while_another_process_records_never_touches_its_files(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl"}
    count = 120
    writer = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(tmp_path), str(count)], stdout=subprocess.PIPE, text=True, env=env, cwd=REPO
    )
    opens = 0
    try:
        while writer.poll() is None:
            assert open_folder(tmp_path) == []  # nothing recovered, nothing quarantined
            for entry in list_episodes(tmp_path, recover=False):
                assert entry.ok, f"{entry.path.name}: {entry.error}"
            opens += 1
    finally:
        out, _ = writer.communicate(timeout=120)
    assert writer.returncode == 0
    saved = [line.split()[1] for line in out.splitlines() if line.startswith("SAVED")]
    assert len(saved) == count - count // 4 and opens > 0
    assert [e.id for e in list_episodes(tmp_path)] == saved
    assert not (tmp_path / "quarantine").exists() and not list(tmp_path.glob("*.partial"))
    assert all(e.ok for e in verify_folder(tmp_path))
