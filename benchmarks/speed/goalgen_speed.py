"""Goal generator speed on this machine: training samples/s and milliseconds per generated goal image.

    python benchmarks/speed/goalgen_speed.py [--configs tiny,cpu,gpu] [--steps 5] [--threads N[,M..]] [--out STEM]
        [--quick]

Training is timed on random tensors of the configuration's resolution with real prompt embeddings
(a full AdamW step: forward, backward, clipping, update), after one warm-up step. Generation is
``GoalGenerator.generate`` with the configuration's sampler and step count, for one image and for a
batch of 8 (per-image time reported). With several ``--threads`` counts, training is timed at each in
the same process, as a ratio to the first (what ``--threads`` of the paper tables' lab buys); generation
at the first. Writes benchmarks/results/goalgen_speed.{md,json} unless --out
says otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
import torch
from report import RESULTS, add_out_option, markdown_table, parse_args, save, settings

from grmg.goalgen import GoalDiffusion, GoalGenerator, get_config
from grmg.goalgen.model import diffusion_loss, noise_scheduler
from grmg.text import get_text_encoder


def train_rate(name: str, batch: int, steps: int) -> float:
    cfg = get_config(name)
    model, sched = GoalDiffusion(cfg), noise_scheduler(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    text = get_text_encoder("cpu")
    prompt = "open the drawer And 30% of the instruction has been completed."
    emb, null = text.encode([prompt] * batch), text.encode([""])
    image = torch.rand(batch, 3, cfg.image_size, cfg.image_size) * 2 - 1
    goal = torch.rand_like(image) * 2 - 1

    def step() -> None:
        opt.zero_grad()
        diffusion_loss(model, cfg, sched, image, goal, emb.tokens, emb.mask, null.tokens, null.mask).backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()

    step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return batch * steps / (time.perf_counter() - t0)


def generate_ms(name: str, batch: int, repeats: int) -> float:
    cfg = get_config(name)
    gen = GoalGenerator(GoalDiffusion(cfg), device="cpu")
    images = np.random.default_rng(0).integers(0, 256, (batch, cfg.image_size, cfg.image_size, 3), dtype=np.uint8)
    gen.generate(images, "open the drawer", 0.3, seed=0)
    t0 = time.perf_counter()
    for k in range(repeats):
        gen.generate(images, "open the drawer", 0.3, seed=k)
    return 1000 * (time.perf_counter() - t0) / (repeats * batch)


def by_threads(row: dict, n: int, base: int) -> str:
    """A training rate at `n` threads and its ratio to the rate at `base` threads, for the table."""
    rates = row["train_samples_per_s_by_threads"]
    return f"{rates[str(n)]:.1f} (x{rates[str(n)] / rates[str(base)]:.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configs", default="tiny,cpu,gpu")
    parser.add_argument("--steps", type=int, default=5, help="timed training steps per configuration")
    # One thread by default: on this 2-core machine two threads were often far slower under any other load.
    parser.add_argument(
        "--threads", default="1", help="torch thread counts, comma-separated: training timed at each (default 1)"
    )
    add_out_option(parser, RESULTS / "goalgen_speed")
    # --quick leaves gpu out: on two loaded cores its warm-up, one step and a few 128 px goals ran past 5 min.
    args = parse_args(parser, quick={"steps": 2, "configs": "tiny,cpu"})
    counts = [int(n) for n in args.threads.split(",")]
    torch.set_num_threads(counts[0])
    batches = {"tiny": 8, "cpu": 16, "gpu": 8}
    rows = {}
    for name in args.configs.split(","):
        cfg = get_config(name)
        params = sum(p.numel() for p in GoalDiffusion(cfg).parameters())
        rates = {}
        for n in counts:
            torch.set_num_threads(n)
            rates[str(n)] = train_rate(name, batches[name], args.steps)
        torch.set_num_threads(counts[0])
        rows[name] = {
            "image_size": cfg.image_size,
            "params_m": params / 1e6,
            "train_batch": batches[name],
            "train_samples_per_s": rates[str(counts[0])],
            "sampler": f"{cfg.sampler} x{cfg.sample_steps}",
            "ms_per_goal_batch1": generate_ms(name, 1, 2),
            "ms_per_goal_batch8": generate_ms(name, 8, 1),
            **({"train_samples_per_s_by_threads": rates} if len(counts) > 1 else {}),
        }
        print(name, rows[name], flush=True)
    table = [
        [name, str(r["image_size"]), f"{r['params_m']:.2f}", f"{r['train_samples_per_s']:.1f} ({r['train_batch']})",
         r["sampler"], f"{r['ms_per_goal_batch1']:.0f}", f"{r['ms_per_goal_batch8']:.0f}"]
        + [by_threads(r, n, counts[0]) for n in counts[1:]]
        for name, r in rows.items()
    ]  # fmt: skip
    headers = ["config", "px", "params (M)", "train samples/s (batch)", "sampler", "ms/goal, batch 1", "ms/goal, b8"]
    headers += [f"train samples/s at {n} threads (x {counts[0]})" for n in counts[1:]]
    md = markdown_table(f"Goal generator speed (CPU, {counts[0]} threads)", headers, table)
    save(args.out, md, {"settings": settings(args), "rows": rows})


if __name__ == "__main__":
    main()
