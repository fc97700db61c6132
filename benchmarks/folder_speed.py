"""Recordings-folder speed: how long `list` (MCAP summaries only), `verify` (every message decoded),
a relabel (byte-preserving rewrite + check) and a video import take on a folder of realistic episodes.

Episodes are real simulator frames (128 px, both cameras, 10 Hz) recorded through EpisodeWriter;
the frames are rendered once and reused so that the benchmark measures the folder, not MuJoCo.

    MUJOCO_GL=egl python benchmarks/folder_speed.py [--episodes 20] [--frames 200]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import numpy as np

from grmg.episodes import EpisodeMeta, EpisodeWriter, import_video, list_episodes, relabel, verify_folder
from grmg.sim.env import EnvConfig, TabletopEnv


def render(frames: int) -> list:
    env = TabletopEnv(EnvConfig(render=True, image_size=128))
    obs = env.reset(0)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(frames):
        action = np.concatenate([rng.uniform(-0.02, 0.02, 3), [0, 0, 0, 1]])
        out.append((obs, action))
        obs = env.step(action)
    env.close()
    return out


def timed(fn):
    start = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--frames", type=int, default=200)
    args = parser.parse_args()
    frames = render(args.frames)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        start = time.perf_counter()
        for i in range(args.episodes):
            meta = EpisodeMeta(id=f"ep{i:03d}", annotation="full", instruction="open the drawer", task="open_drawer",
                               embodiment="arm", source="expert", control_hz=10.0)
            with EpisodeWriter(folder, meta) as w:
                for obs, action in frames:
                    w.add_frame(obs, action)
                w.save(success=True)
        write_s = time.perf_counter() - start
        size_mb = sum(p.stat().st_size for p in folder.glob("*.mcap")) / 1e6
        total = args.episodes * args.frames
        print(f"{args.episodes} episodes x {args.frames} frames (128 px, 2 cameras), {size_mb:.1f} MB")
        print(f"write:   {total / write_s:8.0f} frames/s (JPEG encoding, fsync every 0.5 s / 10 frames)")
        entries, s = timed(lambda: list_episodes(folder))
        assert all(e.ok for e in entries)
        print(f"list:    {s * 1000:8.1f} ms for the folder ({s / args.episodes * 1000:.2f} ms per episode)")
        entries, s = timed(lambda: verify_folder(folder))
        assert all(e.ok for e in entries)
        print(f"verify:  {s:8.2f} s for the folder ({total / s:.0f} frames/s)")
        _, s = timed(lambda: relabel(folder, "ep000", "pull the drawer open"))
        print(f"relabel: {s * 1000:8.1f} ms for one {args.frames}-frame episode (copy, fsync, check, rename)")
        clip = folder / "clip.mp4"
        writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (640, 480))
        for obs, _ in frames:
            writer.write(cv2.resize(cv2.cvtColor(obs.images["static"], cv2.COLOR_RGB2BGR), (640, 480)))
        writer.release()
        _, s = timed(lambda: import_video(clip, "open the drawer", folder / "imported"))
        print(f"import:  {args.frames / s:8.0f} frames/s (640x480 mp4v -> 128 px episode)")


if __name__ == "__main__":
    main()
