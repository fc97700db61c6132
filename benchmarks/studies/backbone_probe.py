"""Is the EfficientNet port right, and do its ImageNet weights see our scene? A linear probe.

    MUJOCO_GL=egl python benchmarks/studies/backbone_probe.py [--resets 400] [--size 64]

Random resets of variants A-C (training) and D (held out) are rendered by the static camera; the
frozen backbone's stride-16 features (what the policy reads) go into a ridge regression that
predicts the three blocks' table positions (x, y of each: 6 numbers). The same probe on the same
network with random weights is the control: if the port were wrong (padding, BatchNorm, the input
scaling), the ImageNet features would carry no more than random ones. Scores are R^2 on resets the
probe was not fitted on (a fifth of A-C, and all of D). Writes benchmarks/results/backbone_probe.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

from grmg.images import resize_square
from grmg.policy.backbone import load_backbone, random_backbone
from grmg.policy.features import encode
from grmg.sim.env import EnvConfig, TabletopEnv

ROOT = Path(__file__).resolve().parents[2]
COLOURS = ("red", "green", "blue")


def scenes(variant: str, seeds: range, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, S, S, 3) static frames and (N, 6) block x, y of random resets."""
    env = TabletopEnv(EnvConfig(variant=variant, image_size=128))
    frames, targets = [], []
    for seed in seeds:
        obs = env.reset(seed)
        world = env.world_state()
        frames.append(resize_square(obs.images["static"], size))
        targets.append(np.concatenate([world.blocks[c].pos[:2] for c in COLOURS]))
    env.close()
    return np.stack(frames), np.stack(targets)


def ridge(x: np.ndarray, y: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mean, scale = x.mean(0), x.std(0) + 1e-6
    z = (x - mean) / scale
    w = np.linalg.solve(z.T @ z + alpha * np.eye(z.shape[1]), z.T @ (y - y.mean(0)))
    return w, mean, scale


def r2(pred: np.ndarray, y: np.ndarray) -> float:
    return float(1 - ((pred - y) ** 2).sum() / ((y - y.mean(0)) ** 2).sum())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--resets", type=int, default=400, help="resets of A-C (default 400; D gets a quarter)")
    ap.add_argument("--size", type=int, default=64, help="static camera size fed to the backbone (default 64)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "backbone_probe")
    args = ap.parse_args()
    torch.set_num_threads(1)
    train_parts = [scenes(v, range(50_000 + i, 50_000 + args.resets, 3), args.size) for i, v in enumerate("ABC")]
    frames = np.concatenate([f for f, _ in train_parts])
    targets = np.concatenate([t for _, t in train_parts])
    d_frames, d_targets = scenes("D", range(60_000, 60_000 + args.resets // 4), args.size)
    cut = len(frames) * 4 // 5
    rows = {}
    for name, net in (("ImageNet weights", load_backbone()), ("random weights", random_backbone(0))):
        feats = encode(net, frames).reshape(len(frames), -1).astype(np.float64)
        d_feats = encode(net, d_frames).reshape(len(d_frames), -1).astype(np.float64)
        best = None
        for alpha in (1.0, 10.0, 100.0, 1000.0):  # chosen on the held-out fifth of A-C only
            w, mean, scale = ridge(feats[:cut], targets[:cut], alpha)
            predict = lambda x, w=w, mean=mean, scale=scale: (x - mean) / scale @ w + targets[:cut].mean(0)  # noqa: E731
            score = r2(predict(feats[cut:]), targets[cut:])
            if best is None or score > best[0]:
                best = (score, alpha, r2(predict(d_feats), d_targets))
        rows[name] = {"r2_heldout_ABC": round(best[0], 3), "r2_D": round(best[2], 3), "alpha": best[1]}
        print(name, rows[name], flush=True)
    result = {"resets_ABC": len(frames), "resets_D": len(d_frames), "size": args.size, "probe": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    lines = [
        f"# Linear probe of the frozen backbone: block positions from {args.size} px static frames",
        "",
        f"`python benchmarks/studies/backbone_probe.py --resets {args.resets} --size {args.size}`",
        "",
        f"{len(frames)} random resets of A-C (probe fitted on 4/5, scored on the rest) and {len(d_frames)} of D "
        "(never fitted). R^2 of the six block coordinates (x, y of red, green, blue) from the stride-16 features.",
        "",
        "| backbone | R^2, held-out A-C | R^2, D | ridge alpha |",
        "|---|---|---|---|",
        *(f"| {k} | {v['r2_heldout_ABC']:.3f} | {v['r2_D']:.3f} | {v['alpha']:g} |" for k, v in rows.items()),
    ]
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
