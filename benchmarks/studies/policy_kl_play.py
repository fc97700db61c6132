"""Is the cVAE latent used on multi-modal data? The KL of the policy's action posterior after the same
pretrain budget on scripted-expert demonstrations (one controller, near-deterministic given what it
sees) and on `play` episodes (several tasks chained in a random order: from one observation the next
actions depend on which task comes next, which the unlabelled window does not say).

    MUJOCO_GL=egl python benchmarks/studies/policy_kl_play.py [--steps 400] [--work DIR]

Both folders come from `python -m grmg.cli data generate` with about the same number of frames; the
model and loop are benchmarks/studies/policy_video_pretrain.py's SMALL configuration and `train`. The reading
is in grmg/policy/cvae.py's docstring: at KL weight 1 a bit in z must buy more than 0.69 of arm loss;
a run at a small KL weight shows whether the latent carries information once it is cheap.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import torch
from policy_video_pretrain import SMALL, generate, train
from report import RESULTS, markdown_table, save, shown

from grmg.episodes import read_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--work", type=Path, default=Path("policy-kl-play"), help="data and run folder")
    parser.add_argument("--expert-episodes", type=int, default=24)
    parser.add_argument("--play-episodes", type=int, default=4)
    parser.add_argument("--play-tasks", type=int, default=6)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kl-weights", default="1.0,0.01", help="w_kl values to train with (1.0 is the paper's)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    folders = {"expert": args.work / "expert", "play": args.work / "play"}
    if not folders["expert"].exists():
        generate(folders["expert"], args.expert_episodes, 0, "--annotation", "no_text")
        generate(folders["play"], args.play_episodes, 0, "--play", "--play-tasks", str(args.play_tasks), tasks=None)
    wall = time.perf_counter()
    rows, runs = [], {}
    for w_kl in (float(w) for w in args.kl_weights.split(",")):
        for name, folder in folders.items():
            key = f"{name} w_kl={w_kl:g}"
            out = args.work / "runs" / key.replace(" ", "_")
            run = train(folder, out, "pretrain", args.steps, args.seed, args.batch_size, model=SMALL.with_(w_kl=w_kl))
            frames = sum(len(read_episode(p, decode_images=False)) for p in folder.glob("*.mcap"))
            last = run["log_last"]
            runs[key] = run | {"frames": frames, "w_kl": w_kl}
            rows.append([name, f"{w_kl:g}", str(frames), f"{run['wall_s']:.0f}", f"{last['kl']:.2e}",
                         f"{last['arm']:.4f}", f"{last['gripper']:.3f}"])  # fmt: skip
            print(json.dumps(runs[key]), flush=True)
    settings = {"model": SMALL.to_json(), **vars(args), "work": shown(args.work)}
    settings["total_wall_s"] = time.perf_counter() - wall
    headers = ["data", "w_kl", "frames", "train s", "KL (last log interval)", "arm", "gripper"]
    md = markdown_table("Policy cVAE: KL on expert vs play data (benchmarks/studies/policy_kl_play.py)", headers, rows)
    save(RESULTS / "policy_kl_play", md, {"settings": settings, "runs": runs}, folders=(args.work,))


if __name__ == "__main__":
    main()
