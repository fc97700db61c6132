"""Is the EfficientNet port right, do its ImageNet weights see our scene, and which cut and camera
size tell the policy where the blocks are? A linear probe.

    MUJOCO_GL=egl python benchmarks/studies/backbone_probe.py [--resets 900] [--sizes 64,96,128]

Random resets of variants A-C (training) and D (held out) are rendered by the static camera; each
backbone cut's features (``grmg.policy.backbone.CUTS``: stride 16 and stride 8) at each size go into
a ridge regression that predicts the three blocks' table positions (x, y of each: 6 numbers). The
same probe on the stride-16 network with random weights is the control: if the port were wrong
(padding, BatchNorm, the input scaling), the ImageNet features would carry no more than random ones.
Scores are R^2 and the mean position error in cm on resets the probe was not fitted on (a fifth of
A-C, and all of D), next to the encoding time: the policy's backbone and size are chosen from this
table. Writes benchmarks/results/backbone_probe.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

from grmg.images import resize_square
from grmg.policy.backbone import CUTS, load_backbone, random_backbone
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
    target = y - y.mean(0)
    if z.shape[1] > z.shape[0]:  # the dual form: the same solution, a system of the sample count's size
        w = z.T @ np.linalg.solve(z @ z.T + alpha * np.eye(z.shape[0]), target)
    else:
        w = np.linalg.solve(z.T @ z + alpha * np.eye(z.shape[1]), target)
    return w, mean, scale


def r2(pred: np.ndarray, y: np.ndarray) -> float:
    return float(1 - ((pred - y) ** 2).sum() / ((y - y.mean(0)) ** 2).sum())


def features(net: torch.nn.Module, frames: np.ndarray, size: int) -> tuple[np.ndarray, float]:
    """Flattened features of 128 px frames resized to ``size``, and the encoding time per frame."""
    resized = np.stack([resize_square(f, size) for f in frames])
    started = time.perf_counter()
    feats = encode(net, resized).reshape(len(frames), -1).astype(np.float64)
    return feats, (time.perf_counter() - started) / len(frames)


Split = tuple[np.ndarray, np.ndarray]  # features, block positions


def probe(train: Split, held: Split, d: Split) -> dict:
    """The ridge probe with alpha chosen on the held-out fifth of A-C only, scored there and on D."""
    (x, y), (xh, yh), (xd, yd) = train, held, d
    best = None
    for alpha in (1.0, 10.0, 100.0, 1000.0):
        w, mean, scale = ridge(x, y, alpha)
        predict = lambda z, w=w, mean=mean, scale=scale: (z - mean) / scale @ w + y.mean(0)  # noqa: E731
        score = r2(predict(xh), yh)
        if best is None or score > best["r2_heldout_ABC"]:
            best = {
                "r2_heldout_ABC": round(score, 3),
                "r2_D": round(r2(predict(xd), yd), 3),
                "cm_heldout_ABC": round(cm(predict(xh), yh), 2),
                "cm_D": round(cm(predict(xd), yd), 2),
                "cm_x_heldout_ABC": round(axis_cm(predict(xh), yh, 0), 2),
                "cm_y_heldout_ABC": round(axis_cm(predict(xh), yh, 1), 2),
                "alpha": alpha,
            }
    return best


def cm(pred: np.ndarray, y: np.ndarray) -> float:
    """Mean distance between predicted and true block positions, in cm."""
    return float(np.linalg.norm((pred - y).reshape(len(y), -1, 2), axis=-1).mean() * 100)


def axis_cm(pred: np.ndarray, y: np.ndarray, axis: int) -> float:
    """Mean absolute error along one table axis (0: x, towards the static camera; 1: y, across), in cm."""
    return float(np.abs((pred - y).reshape(len(y), -1, 2)[..., axis]).mean() * 100)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--resets", type=int, default=900, help="resets of A-C (default 900; D gets a quarter)")
    ap.add_argument("--sizes", default="64,96,128", help="static camera sizes fed to the backbone (default 64,96,128)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "backbone_probe")
    args = ap.parse_args()
    torch.set_num_threads(1)
    sizes = [int(s) for s in args.sizes.split(",")]
    train_parts = [scenes(v, range(50_000 + i, 50_000 + args.resets, 3), 128) for i, v in enumerate("ABC")]
    frames = np.concatenate([f for f, _ in train_parts])
    targets = np.concatenate([t for _, t in train_parts])
    d_frames, d_targets = scenes("D", range(60_000, 60_000 + args.resets // 4), 128)
    cut = len(frames) * 4 // 5
    nets = [(name, "ImageNet weights", load_backbone(name)) for name in CUTS]
    nets.append(("efficientnet-lite0", "random weights", random_backbone(0)))
    rows = []
    for name, weights, net in nets:
        for size in sizes:
            feats, seconds = features(net, frames, size)
            d_feats, _ = features(net, d_frames, size)
            scores = probe((feats[:cut], targets[:cut]), (feats[cut:], targets[cut:]), (d_feats, d_targets))
            grid = -(-size // CUTS[name].stride)
            rows.append({"backbone": name, "weights": weights, "size": size, "grid": grid,
                         "ms_per_frame": round(seconds * 1000, 2), **scores})  # fmt: skip
            print(rows[-1], flush=True)
    baseline = cm(np.broadcast_to(targets[:cut].mean(0), targets[cut:].shape), targets[cut:])
    result = {"resets_ABC": len(frames), "resets_D": len(d_frames), "mean_guess_cm": round(baseline, 2), "probe": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    lines = [
        "# Linear probe of the frozen backbone: where are the blocks?",
        "",
        f"`python benchmarks/studies/backbone_probe.py --resets {args.resets} --sizes {args.sizes}`",
        "",
        f"{len(frames)} random resets of A-C (probe fitted on 4/5, scored on the rest) and {len(d_frames)} of D "
        "(never fitted), static camera rendered at 128 px and resized. A ridge regression predicts the six block "
        "coordinates (x, y of red, green, blue) from the flattened features; R^2 and the mean distance between "
        f"predicted and true block positions. Guessing the mean position misses by {baseline:.1f} cm. The static "
        "camera looks along -x from 1.05 m, so x is its depth axis: at 64 px a pixel spans about 1.9 cm of x and "
        "1.5 cm of y. Encoding time is one thread, batches of 64.",
        "",
        "| backbone | weights | px | cells | R^2 held-out A-C | R^2 D | cm held-out A-C | x / y cm | cm D | ms/frame |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *(
            f"| {r['backbone']} | {r['weights']} | {r['size']} | {r['grid']}x{r['grid']} | {r['r2_heldout_ABC']:.3f} "
            f"| {r['r2_D']:.3f} | {r['cm_heldout_ABC']:.1f} | {r['cm_x_heldout_ABC']:.1f} / "
            f"{r['cm_y_heldout_ABC']:.1f} | {r['cm_D']:.1f} | {r['ms_per_frame']:.1f} |"
            for r in rows
        ),
    ]
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
