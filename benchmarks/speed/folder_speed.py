"""Recordings-folder speed: how long `list` (MCAP summaries only), `verify` (every message decoded),
a relabel (byte-preserving rewrite + check) and a video import take on a folder of realistic episodes.

Episodes are real simulator frames (128 px, both cameras, 10 Hz) recorded through EpisodeWriter;
the frames are rendered once and reused so that the benchmark measures the folder, not MuJoCo.

    MUJOCO_GL=egl python benchmarks/speed/folder_speed.py [--episodes 20] [--frames 200] [--out STEM]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import cv2
import numpy as np
from report import add_out_option, markdown_table, parse_args, save, settings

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
    add_out_option(parser, None)
    args = parse_args(parser)
    frames = render(args.frames)
    total = args.episodes * args.frames
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        start = time.perf_counter()
        for i in range(args.episodes):
            meta = EpisodeMeta(
                id=f"ep{i:03d}",
                annotation="full",
                instruction="open the drawer",
                task="open_drawer",
                embodiment="arm",
                source="expert",
                control_hz=10.0,
            )
            with EpisodeWriter(folder, meta) as w:
                for obs, action in frames:
                    w.add_frame(obs, action)
                w.save(success=True)
        r = {"write_frames_per_s": total / (time.perf_counter() - start)}
        r["mb_per_episode"] = sum(p.stat().st_size for p in folder.glob("*.mcap")) / 1e6 / args.episodes
        entries, s = timed(lambda: list_episodes(folder))
        assert all(e.ok for e in entries)
        r["list_ms"], r["list_ms_per_episode"] = 1000 * s, 1000 * s / args.episodes
        entries, s = timed(lambda: verify_folder(folder))
        assert all(e.ok for e in entries)
        r["verify_s"], r["verify_frames_per_s"] = s, total / s
        _, s = timed(lambda: relabel(folder, "ep000", "pull the drawer open"))
        r["relabel_ms"] = 1000 * s
        clip = folder / "clip.mp4"
        writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (640, 480))
        for obs, _ in frames:
            writer.write(cv2.resize(cv2.cvtColor(obs.images["static"], cv2.COLOR_RGB2BGR), (640, 480)))
        writer.release()
        _, s = timed(lambda: import_video(clip, "open the drawer", folder / "imported"))
        r["import_frames_per_s"] = args.frames / s
    rows = [
        ["write", f"{r['write_frames_per_s']:.0f} frames/s", "JPEG encoding, fsync every 0.5 s / 10 frames"],
        ["list", f"{r['list_ms']:.1f} ms", f"the folder ({r['list_ms_per_episode']:.2f} ms per episode)"],
        ["verify", f"{r['verify_s']:.2f} s", f"the folder ({r['verify_frames_per_s']:.0f} frames/s)"],
        ["relabel", f"{r['relabel_ms']:.1f} ms", f"one {args.frames}-frame episode (copy, fsync, check, rename)"],
        ["import", f"{r['import_frames_per_s']:.0f} frames/s", "640x480 mp4v -> 128 px episode"],
    ]
    title = (f"Recordings folder: {args.episodes} episodes x {args.frames} frames (128 px, 2 cameras), "
             f"{r['mb_per_episode']:.2f} MB per episode")  # fmt: skip
    save(args.out, markdown_table(title, ["operation", "time", "for"], rows), {"settings": settings(args), **r})


if __name__ == "__main__":
    main()
