"""Runs INSIDE the LeRobot side environment: a small dataset written by LeRobot itself
(``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` with its defaults, so AV1 video from
libsvtav1), for benchmarks/studies/lerobot_check.py to import with ``grmg data import``.

    python write_dataset.py --root OUT --truth TRUTH_DIR [--episodes 3] [--frames 24]

It is "someone else's" dataset: a 6-D action and state and one non-square camera
(``observation.images.front``, 96 x 128), so the import must make it video (``no_action``)
episodes with each episode's task. TRUTH_DIR gets ``frames_ep{e}.npy`` (the images given to
LeRobot) and ``tasks.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

HEIGHT, WIDTH = 96, 128
TASKS = ("stack the cups", "wipe the table", "open the box")


def frame(episode: int, index: int) -> np.ndarray:
    """A smooth background and a bright square that moves with the frame index: frames differ."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH]
    image = np.stack([x * 2, y * 2, np.full_like(x, 40 * episode)], axis=-1).astype(np.uint8)
    top, left = 10 + (index * 3) % (HEIGHT - 30), 20 + (index * 4) % (WIDTH - 40)
    image[top : top + 20, left : left + 20] = (255, 255, 255)
    return image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, required=True)
    parser.add_argument("--truth", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--frames", type=int, default=24)
    args = parser.parse_args()
    names = [f"motor_{i}" for i in range(6)]
    features = {
        "action": {"dtype": "float32", "shape": (6,), "names": names},
        "observation.state": {"dtype": "float32", "shape": (6,), "names": names},
        "observation.images.front": {
            "dtype": "video",
            "shape": (HEIGHT, WIDTH, 3),
            "names": ["height", "width", "channels"],
        },
    }
    ds = LeRobotDataset.create("someone/else", fps=10, features=features, root=args.root, robot_type="other_arm")
    args.truth.mkdir(parents=True, exist_ok=True)
    tasks = {}
    for e in range(args.episodes):
        images = [frame(e, i) for i in range(args.frames + e)]
        for i, image in enumerate(images):
            values = np.full(6, e + i / 100, dtype=np.float32)
            ds.add_frame(
                {"action": values, "observation.state": values, "observation.images.front": image, "task": TASKS[e % 3]}
            )
        ds.save_episode()
        np.save(args.truth / f"frames_ep{e}.npy", np.stack(images))
        tasks[e] = TASKS[e % 3]
    ds.finalize()
    (args.truth / "tasks.json").write_text(json.dumps(tasks))
    print(json.dumps({"codec": ds.meta.info["features"]["observation.images.front"]["info"]["video.codec"]}))


if __name__ == "__main__":
    main()
