"""Policy speed per configuration: training samples/s through the real pipeline (generated MCAP
episodes, frame cache, MiniLM text, the shared Trainer's step with clipping and EMA) and
milliseconds per `Policy.act` call with a full history (T = h) and at a subtask's start (T = 1).

    MUJOCO_GL=egl python benchmarks/speed/policy_speed.py [--configs tiny,cpu,gpu] [--threads 2] [--out STEM] [--quick]

Training samples/s is the Trainer's own figure (log.jsonl, checkpoint time excluded) over the second
half of the run, so the first steps' warm-up does not count. The gpu configuration runs here with a
small batch and few steps: on a CPU it only shows that the code runs and roughly how heavy it is.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
import torch
from report import add_out_option, markdown_table, parse_args, save, settings

from grmg.episodes import read_episode
from grmg.generation import GenerateConfig, generate
from grmg.images import resize_square
from grmg.policy import Policy, get_config
from grmg.policy.train_task import TRAIN_PRESETS, PolicyTask
from grmg.train import TrainConfig, Trainer

# (batch size, steps) measured per configuration; gpu is cut down so that it fits a CPU run.
RUNS = {"tiny": (8, 20), "tiny-lite0": (8, 20), "cpu": (32, 8), "cpu-vit": (32, 8), "gpu": (4, 4)}


def train_rate(name: str, data: Path, work: Path) -> float:
    batch, steps = RUNS[name]
    task = PolicyTask(data, get_config(name), cache_dir=work / "cache")
    base = TRAIN_PRESETS[name]
    config = TrainConfig(
        **{
            **base.to_json(),
            "steps": steps,
            "batch_size": batch,
            "log_every": steps // 2,
            "ckpt_every": steps,
            "num_workers": 0,
            "device": "cpu",
        }
    )
    Trainer(task, config, work / name, progress=False).fit()
    last = (work / name / "log.jsonl").read_text().splitlines()[-1]
    return float(json.loads(last)["samples_per_s"])


def act_ms(name: str, data: Path, calls: int) -> dict[str, float]:
    """``Policy.act`` on a recorded episode's first frames, at the resolution an agent keeps them."""
    cfg = get_config(name)
    policy = Policy(PolicyTask(data, cfg).build_model(), device="cpu")
    episode = read_episode(min(data.glob("*.mcap")))
    size, h = cfg.input_size, cfg.history
    keep = (lambda f: f) if size is None else (lambda f: resize_square(f, size))
    static, wrist = (np.stack([keep(f) for f in episode.images[c][:h]]) for c in ("static", "wrist"))
    goal = keep(episode.images["static"][-1])
    out = {}
    for key, t in (("act_ms_full", h), ("act_ms_first", 1)):
        args = (static[:t], wrist[:t], episode.states[:t], "open the drawer", goal)
        policy.act(*args)  # warm-up (and the instruction's embedding)
        times = []
        for _ in range(calls):
            start = time.perf_counter()
            policy.act(*args)
            times.append(time.perf_counter() - start)
        out[key] = 1000 * float(np.median(times))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configs", default="tiny,cpu,gpu")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads(), help="torch CPU threads")
    parser.add_argument("--calls", type=int, default=20, help="act calls timed per history length")
    add_out_option(parser, None)
    args = parse_args(parser, quick={"calls": 8})
    torch.set_num_threads(args.threads)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "recordings"
        generate(GenerateConfig(out=data, episodes=6, image_size=128))
        for name in args.configs.split(","):
            params = sum(p.numel() for p in PolicyTask(data, get_config(name)).build_model().parameters())
            row = {"config": name, "params_M": params / 1e6, "batch": RUNS[name][0], "threads": args.threads}
            row["train_samples_per_s"] = train_rate(name, data, Path(tmp))
            row.update(act_ms(name, data, args.calls if name != "gpu" else min(args.calls, 5)))
            rows.append(row)
            print(json.dumps(row), flush=True)
    table = [[r["config"], f"{r['params_M']:.2f}", str(r["batch"]), f"{r['train_samples_per_s']:.1f}",
              f"{r['act_ms_full']:.1f}", f"{r['act_ms_first']:.1f}"] for r in rows]  # fmt: skip
    headers = ["config", "params (M)", "batch", "train samples/s", "act ms (T=h)", "act ms (T=1)"]
    md = markdown_table(f"Policy speed (CPU, {args.threads} threads)", headers, table)
    save(args.out, md, {"settings": settings(args), "rows": rows})


if __name__ == "__main__":
    main()
