"""Does the policy's video stage help when action data is scarce? Few fully-annotated demonstrations,
many videos without actions (arm videos and hand-embodiment videos, `no_action`), one finetune step
budget, two initialisations:

- scratch: `--stage finetune` from random weights;
- video:   `--stage video` on every episode of the folder, then `--stage finetune --init` from it.

    MUJOCO_GL=egl python benchmarks/studies/policy_video_pretrain.py [--seeds 0,1] [--work DIR]

Data comes from `python -m grmg.cli data generate` (scripted expert; 32 px). The measure is the
held-out action loss (SmoothL1 of the scaled arm actions, BCE of the gripper; z = 0, EMA weights) on
fully-annotated demonstrations from resets never used for training, plus the held-out future-frame
and progress losses, and the same action loss on the training demonstrations (the memorisation gap).
The model is a reduced `cpu-vit` configuration (SMALL below: 32 px, h = 4) so that the whole run fits
about 30 minutes of one torch thread; the training loop is the shared Trainer, run in process
through `PolicyTask`, so the held-out losses are scored on the model in hand.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import torch
from report import RESULTS, markdown_table, save

from grmg.checkpoint import load_checkpoint
from grmg.datasets import PolicyDataset, Selection, default_cache_dir
from grmg.policy import PolicyModel, get_config
from grmg.policy.losses import masked_terms, training_forward
from grmg.policy.train_task import PolicyTask, data_config
from grmg.train import TrainConfig, Trainer

TASKS = "open_drawer,close_drawer,slide_door_left,slide_door_right,turn_on_light,turn_off_light"
IMAGE_SIZE = 32
SMALL = get_config("cpu-vit").with_(  # the ViT learnt from scratch, as the committed results used
    image_size=IMAGE_SIZE,
    history=4,
    d_model=64,
    layers=3,
    enc_dim=32,
    enc_heads=2,
    cvae_dim=32,
    aux_heads=2,
    dec_patch=8,
    dec_dim=32,
    shift_augment=2,
)
EVAL_TERMS = ("arm", "gripper", "future_static", "future_wrist", "progress", "kl")


def generate(out: Path, episodes: int, seed: int, *options: str, tasks: str | None = TASKS) -> None:
    """`grmg data generate` as a user runs it (a subprocess of the CLI); ``tasks`` None for --play."""
    cmd = [sys.executable, "-m", "grmg.cli", "data", "generate", "--out", str(out), "--episodes", str(episodes)]
    cmd += (["--tasks", tasks] if tasks else []) + ["--seed", str(seed), "--image-size", str(IMAGE_SIZE), *options]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def make_data(work: Path, args: argparse.Namespace) -> dict[str, int]:
    """train/: few full demos + many no_action videos; heldout/: full demos from other resets."""
    per = len(TASKS.split(","))
    sizes = {
        "full_demos": per * args.demos_per_task,
        "arm_videos": per * args.arm_videos_per_task,
        "hand_videos": per * args.hand_videos_per_task,
        "heldout_demos": per * args.heldout_per_task,
    }
    if not (work / "train").exists():
        generate(work / "train", sizes["full_demos"], 0)
        generate(work / "train", sizes["arm_videos"], 1000, "--annotation", "no_action")
        generate(work / "train", sizes["hand_videos"], 2000, "--embodiment", "hand")
        generate(work / "heldout", sizes["heldout_demos"], 5000)
    return sizes


def train(
    data: Path, run: Path, stage: str, steps: int, seed: int, batch_size: int, init: Path | None = None, model=SMALL
) -> dict:
    """One run of ``stage`` on the recordings folder ``data`` into ``run``; its wall time and last log line."""
    task = PolicyTask(data, model, stage=stage, init=init, cache_dir=default_cache_dir(data))
    config = TrainConfig(
        steps=steps,
        batch_size=batch_size,
        lr=1e-3,
        warmup_steps=steps // 10,
        log_every=max(1, steps // 10),
        ckpt_every=steps,
        keep_checkpoints=1,
        seed=seed,
        device="cpu",
    )
    start = time.perf_counter()
    result = Trainer(task, config, run, progress=False).fit()
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    return {"run": str(result.checkpoint), "wall_s": time.perf_counter() - start, "log_last": log[-1]}


@torch.no_grad()
def evaluate(weights: dict[str, torch.Tensor] | None, folder: Path, seed: int = 0) -> dict[str, float]:
    """Masked means of the loss terms over every window of the folder's full episodes, in eval mode
    (z = 0: the actions inference takes). ``weights`` None: the untrained network (seeded init)."""
    torch.manual_seed(seed)
    model = PolicyModel(SMALL)
    if weights is not None:
        model.load_state_dict(weights)
    model.eval()
    task = PolicyTask(folder, SMALL, stage="finetune", cache_dir=default_cache_dir(folder))
    ds = PolicyDataset.from_folder(folder, Selection(annotations=("full",)), data_config(SMALL), task.cache_dir)
    sums: dict[str, float] = dict.fromkeys(EVAL_TERMS, 0.0)
    counts: dict[str, float] = dict.fromkeys(EVAL_TERMS, 0.0)
    for first in range(0, len(ds), 128):
        batch = task.collate([ds[i] for i in range(first, min(first + 128, len(ds)))])
        for name, (values, mask) in masked_terms(training_forward(model, batch, SMALL), batch, SMALL).items():
            mask = mask.to(values.dtype).expand_as(values)
            sums[name] += (values * mask).sum().item()
            counts[name] += mask.sum().item()
    return {name: sums[name] / max(counts[name], 1.0) for name in EVAL_TERMS} | {"windows": len(ds)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--work", type=Path, default=Path("policy-video-pretrain"), help="data and run folder")
    parser.add_argument("--seeds", default="0,1", help="training seeds (each trains all arms)")
    parser.add_argument("--demos-per-task", type=int, default=2)
    parser.add_argument("--arm-videos-per-task", type=int, default=5)
    parser.add_argument("--hand-videos-per-task", type=int, default=10)
    parser.add_argument("--heldout-per-task", type=int, default=3)
    parser.add_argument("--video-steps", type=int, default=600)
    parser.add_argument("--finetune-steps", type=int, default=400)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    wall = time.perf_counter()
    sizes = make_data(args.work, args)
    data_s = time.perf_counter() - wall
    runs = []
    for seed in (int(s) for s in args.seeds.split(",")):
        data, runs, batch = args.work / "train", args.work / "runs", args.batch_size
        video = train(data, runs / f"video-s{seed}", "video", args.video_steps, seed, batch)
        arms = {
            "untrained": None,
            "video stage only": video,
            "scratch": train(data, runs / f"scratch-s{seed}", "finetune", args.finetune_steps, seed, batch),
            "video init": train(
                data, runs / f"init-s{seed}", "finetune", args.finetune_steps, seed, batch, init=Path(video["run"])
            ),
        }
        for arm, run in arms.items():
            weights = None if run is None else load_checkpoint(run["run"])[1]
            record = {"arm": arm, "seed": seed, "wall_s": None if run is None else run["wall_s"]}
            record["heldout"] = evaluate(weights, args.work / "heldout", seed)
            record["train"] = evaluate(weights, args.work / "train", seed)
            record["final_log"] = None if run is None else run["log_last"]
            runs.append(record)
            print(json.dumps(record), flush=True)
    settings = {
        "model": SMALL.to_json(),
        "batch_size": args.batch_size,
        "video_steps": args.video_steps,
        "finetune_steps": args.finetune_steps,
        "seeds": args.seeds,
        "tasks": TASKS,
        "image_size": IMAGE_SIZE,
        "threads": args.threads,
        "data": sizes,
        "data_generate_s": data_s,
        "total_wall_s": time.perf_counter() - wall,
    }
    rows = [
        [
            r["arm"],
            str(r["seed"]),
            "-" if r["wall_s"] is None else f"{r['wall_s']:.0f}",
            f"{r['heldout']['arm']:.4f}",
            f"{r['heldout']['gripper']:.3f}",
            f"{r['train']['arm']:.4f}",
            f"{r['heldout']['future_static']:.3f}",
            f"{r['heldout']['progress']:.4f}",
            "-" if r["final_log"] is None else f"{r['final_log']['kl']:.1e}",
        ]
        for r in runs
    ]
    headers = ["init", "seed", "train s", "held-out arm", "held-out gripper", "train arm", "held-out future static",
               "held-out progress", "final KL"]  # fmt: skip
    title = "Policy: video pretraining with scarce action data (benchmarks/studies/policy_video_pretrain.py)"
    md = markdown_table(title, headers, rows)
    save(RESULTS / "policy_video_pretrain", md, {"settings": settings, "runs": runs}, folders=(args.work,))


if __name__ == "__main__":
    main()
