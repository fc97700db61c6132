"""Runs INSIDE the LeRobot side environment (benchmarks/studies/lerobot_check.py starts it): LeRobot's own
``LeRobotDataset`` opens our export and every frame of the first episodes is read and compared with
the frames, actions and states our episode files hold.

    python read_export.py --root DATASET --truth TRUTH_DIR --episodes K --json OUT.json

TRUTH_DIR has, per checked episode i, ``ep{i}_static.npy``, ``ep{i}_wrist.npy`` (N, H, W, 3) uint8
(our JPEG-decoded frames), ``ep{i}_action.npy`` and ``ep{i}_state.npy`` (float32), and
``tasks.json`` (episode index -> the task string the export should give it), written by the
caller. Nothing of grmg is imported here: this side has LeRobot and its torch only.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

REPO_ID = "grmg/lerobot-check"
CAMERAS = {"static": "observation.images.static", "wrist": "observation.images.wrist"}
CHUNK = 10  # an ACT-style action chunk: actions t .. t+9
SAME_DB = 45.0  # two recorded frames closer than this are the same picture up to JPEG noise


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 10 * np.log10(255.0**2 / max(mse, 1e-12))


def check_backend(root: Path, truth: Path, episodes: int, backend: str) -> dict:
    """Read every frame of the first ``episodes`` episodes through LeRobotDataset.__getitem__."""
    ds = LeRobotDataset(REPO_ID, root=root, video_backend=backend)
    info = ds.meta.info
    out = {
        "backend": backend,
        "total_frames": len(ds),
        "total_episodes": ds.num_episodes,
        "info_total_frames": info["total_frames"],
        "frames_checked": 0,
        "episode_frames_match": True,
        "actions_exact": True,
        "states_exact": True,
        "index_fields_ok": True,
        "tasks_ok": True,
        "shapes": {},
        "psnr_min": {},
        "psnr_mean": {},
        "best_match_is_own_frame": {},
    }
    tasks = json.loads((truth / "tasks.json").read_text())
    psnrs = {cam: [] for cam in CAMERAS}
    aligned = {cam: 0 for cam in CAMERAS}
    compared = {cam: 0 for cam in CAMERAS}
    start = time.monotonic()
    for e in range(episodes):
        record = ds.meta.episodes[e]
        first, last = record["dataset_from_index"], record["dataset_to_index"]
        images = {cam: np.load(truth / f"ep{e}_{cam}.npy") for cam in CAMERAS}
        actions, states = np.load(truth / f"ep{e}_action.npy"), np.load(truth / f"ep{e}_state.npy")
        out["episode_frames_match"] &= (last - first) == len(actions) == record["length"]
        for j, idx in enumerate(range(first, last)):
            item = ds[idx]
            out["index_fields_ok"] &= (
                int(item["episode_index"]) == e and int(item["frame_index"]) == j and int(item["index"]) == idx
            )
            out["tasks_ok"] &= item["task"] == tasks[str(e)]
            out["actions_exact"] &= bool(np.array_equal(item["action"].numpy(), actions[j]))
            out["states_exact"] &= bool(np.array_equal(item["observation.state"].numpy(), states[j]))
            for cam, key in CAMERAS.items():
                frame = item[key]
                out["shapes"][key] = [list(frame.shape), str(frame.dtype)]
                pixels = (frame.permute(1, 2, 0).numpy() * 255.0).round().clip(0, 255).astype(np.uint8)
                own = psnr(pixels, images[cam][j])
                psnrs[cam].append(own)
                # Alignment: closer to its own recorded frame than to a neighbour that visibly differs
                # from it (a still arm gives neighbours within compression noise of each other).
                moving = [
                    k
                    for k in (j - 1, j + 1)
                    if 0 <= k < len(actions) and psnr(images[cam][k], images[cam][j]) < SAME_DB
                ]
                if moving:
                    compared[cam] += 1
                    aligned[cam] += int(own > max(psnr(pixels, images[cam][k]) for k in moving))
            out["frames_checked"] += 1
    out["read_s"] = time.monotonic() - start
    out["stats_shapes"] = {key: list(np.shape(ds.meta.stats[key]["mean"])) for key in ("action", *CAMERAS.values())}
    out["frames_per_s"] = out["frames_checked"] / out["read_s"]
    for cam, key in CAMERAS.items():
        out["psnr_min"][key] = min(psnrs[cam])
        out["psnr_mean"][key] = float(np.mean(psnrs[cam]))
        out["best_match_is_own_frame"][key] = [aligned[cam], compared[cam]]
    return out


def check_chunks(root: Path) -> dict:
    """ACT's view: action chunks of CHUNK steps through delta_timestamps and a DataLoader; past an
    episode's end the chunk is padded and flagged."""
    deltas = {"action": [i / 10 for i in range(CHUNK)]}
    ds = LeRobotDataset(REPO_ID, root=root, delta_timestamps=deltas)
    loader = torch.utils.data.DataLoader(ds, batch_size=16, shuffle=True, generator=torch.Generator().manual_seed(0))
    batch = next(iter(loader))
    last = ds.meta.episodes[0]["dataset_to_index"] - 1
    end = ds[last]
    return {
        "batch_action_shape": list(batch["action"].shape),
        "batch_image_shape": list(batch[CAMERAS["static"]].shape),
        "last_frame_pad": end["action_is_pad"].tolist(),
        "padding_ok": bool(not end["action_is_pad"][0] and end["action_is_pad"][1:].all()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, required=True)
    parser.add_argument("--truth", type=Path, required=True)
    parser.add_argument("--episodes", type=int, required=True)
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    import av
    import lerobot
    import torchcodec

    result = {
        "versions": {
            "lerobot": lerobot.__version__,
            "torch": torch.__version__,
            "torchcodec": torchcodec.__version__,
            "av": av.__version__,
        },
        "backends": [check_backend(args.root, args.truth, args.episodes, b) for b in ("torchcodec", "pyav")],
        "chunks": check_chunks(args.root),
    }
    args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
