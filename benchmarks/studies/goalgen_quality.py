"""Goal image quality of trained goal generators on the same held-out frames, against copying the frame.

    MUJOCO_GL=egl python benchmarks/studies/goalgen_quality.py --data DATA --runs NAME=RUN [NAME=RUN ...] \
        [--samples 96] [--sweep-samples 24] [--sampling ddim10|saved] [--split heldout|all] \
        [--out benchmarks/results/goalgen_cpu_quality]

Every run is scored with `grmg.evaluation.goal_eval` (the code behind `grmg eval --goal-images`) on the
same frames of DATA's held-out episodes (``--split all``: every episode, for a folder of fresh
episodes none of the runs trained on), next to the trivial generator that returns the current frame,
on the full frame (MSE, PSNR of the mean MSE, SSIM) and on the changed region (PSNR), with each
region's difference from copying in dB. ``--sampling ddim10`` scores every run with 10 DDIM steps at
guidance 7.5 / 2.5; ``saved``, with the sampling settings each checkpoint saved (what the agent uses).
A guidance sweep on the first ``--sweep-samples`` frames shows how much the two scales matter. Each
run's model config (parameterisation), steps, first/last logged loss and logged training throughput
are read from its folder, with the frames it is conditioned on (``past_offset``) and the share of
its training batches at the sampler's timestep (``sampler_timestep_share``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
import torch
from report import RESULTS, add_out_option, markdown_table, save, shown

from grmg.checkpoint import load_checkpoint
from grmg.evaluation.goal_eval import GoalEvalSettings, evaluate_goal_images
from grmg.evaluation.goal_metrics import GoalImageScores
from grmg.goalgen import GoalGenerator
from grmg.pretrained import resolve

# ddim10: one sampling for every run, the one both models shipped with at first (DDIM's own "leading" spacing).
DDIM10 = {
    "sampler": "ddim",
    "sample_steps": 10,
    "timestep_spacing": "leading",
    "text_guidance": 7.5,
    "image_guidance": 2.5,
}
SAMPLINGS = {"ddim10": DDIM10, "saved": {}}
SWEEP = ((7.5, 2.5), (3.0, 1.5), (1.5, 1.2), (1.0, 1.0))  # (text, image) guidance


def run_info(run: Path) -> dict:
    """What the run folder says about the training; an exported checkpoint (the shipped one) has no
    log, so its loss and throughput are None."""
    config, _ = load_checkpoint(run)
    log_file = run / "log.jsonl"
    log = [json.loads(line) for line in log_file.read_text().splitlines() if line.strip()] if log_file.is_file() else []
    m = config["model"]
    return {
        "step": config["step"],
        "target": m.get("target", "image"),
        "prediction": m.get("prediction", "epsilon"),
        "past_offset": m.get("past_offset", 0),
        "sampler_timestep_share": m.get("sampler_timestep_share", 0.0),
        "batch_size": config["train"]["batch_size"],
        "loss_first": log[0]["loss"] if log else None,
        "loss_last": log[-1]["loss"] if log else None,
        "median_samples_s": float(np.median([r["samples_per_s"] for r in log])) if log else None,
    }


def cells(s: GoalImageScores) -> list[str]:
    return [f"{s.mse:.0f}", f"{s.psnr:.2f}", f"{s.ssim:.3f}"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="recordings folder the runs trained on (its held-out side is scored)")
    ap.add_argument("--runs", nargs="+", required=True, metavar="NAME=RUN", help="goal generator runs to compare")
    ap.add_argument("--samples", type=int, default=96, help="held-out frames scored per run (default 96)")
    ap.add_argument("--sweep-samples", type=int, default=24, help="frames for the guidance sweep (0: no sweep)")
    sampling_help = "ddim10: 10 DDIM steps for every run (default); saved: each checkpoint's own settings"
    ap.add_argument("--sampling", choices=sorted(SAMPLINGS), default="ddim10", help=sampling_help)
    split_help = "heldout: the held-out side of DATA (default); all: every episode of DATA"
    ap.add_argument("--split", choices=["heldout", "all"], default="heldout", help=split_help)
    add_out_option(ap, RESULTS / "goalgen_cpu_quality")
    args = ap.parse_args()
    torch.set_num_threads(1)

    settings = GoalEvalSettings(samples=args.samples, split=args.split)
    sampling = SAMPLINGS[args.sampling]
    results = {"data": shown(args.data), "samples": args.samples, "split": args.split, "sampling": args.sampling}
    rows, results["runs"] = [], {}
    copy = None
    for spec in args.runs:
        name, _, path = spec.partition("=")
        run = resolve(path, "goalgen")  # "default": the shipped checkpoint
        gen = GoalGenerator.from_checkpoint(run, device="cpu", **sampling)
        start = time.perf_counter()
        report = evaluate_goal_images(gen, args.data, settings, progress=False)
        wall = time.perf_counter() - start
        copy = report.copy_current_frame  # the same frames for every run
        sweep = []
        for text, image in SWEEP[: 0 if args.sweep_samples == 0 else None]:
            guidance = {"text_guidance": text, "image_guidance": image}
            g = GoalGenerator.from_checkpoint(run, device="cpu", **(sampling | guidance))
            s = evaluate_goal_images(g, args.data, replace(settings, samples=args.sweep_samples), progress=False)
            sweep.append({"text_guidance": text, "image_guidance": image, **s.generated.to_json()})
        info = run_info(run)
        scores = report.generated
        gain = {region: getattr(scores, region).psnr - getattr(copy, region).psnr for region in ("full", "changed")}
        sampled = gen.config
        info["sampling"] = (
            f"{sampled.sampler} x{sampled.sample_steps} @ {sampled.text_guidance}/{sampled.image_guidance}"
        )
        results["runs"][name] = {"run": shown(run), **info, "scores": scores.to_json(), "vs_copy_db": gain,
                                 "eval_s": round(wall, 1), "guidance_sweep": sweep}  # fmt: skip
        loss = "-" if info["loss_last"] is None else f"{info['loss_last']:.4f}"
        frames_in = f"current, {info['past_offset']} back" if info["past_offset"] else "current"
        share = f"{info['sampler_timestep_share']:g}"
        rows.append([name, f"{info['target']} / {info['prediction']}", frames_in, share, str(info["step"]), loss,
                     info["sampling"], *cells(scores.full), f"{scores.changed.psnr:.2f}", f"{gain['full']:+.2f}",
                     f"{gain['changed']:+.2f}"])  # fmt: skip
        print(f"{name}: {scores.to_json()} ({wall:.0f} s)", flush=True)
    results["copy_current_frame"] = copy.to_json()
    rows.append(["copy of the current frame", *["-"] * 6, *cells(copy.full), f"{copy.changed.psnr:.2f}",
                 "-", "-"])  # fmt: skip
    header = ["goals", "diffused / predicted", "frames in", "at the sampler's timestep", "steps", "last loss",
              "sampling", "MSE (0-255)", "PSNR dB", "SSIM", "changed PSNR dB", "vs copy, full dB",
              "vs copy, changed dB"]  # fmt: skip
    episodes = "held-out episodes" if args.split == "heldout" else "every episode"
    how = "10 DDIM steps" if args.sampling == "ddim10" else "each checkpoint's saved sampling"
    note = (
        f"{args.samples} frames of {episodes} of `{results['data']}`; {how}"
        f"{', guidance text 7.5 / image 2.5' if args.sampling == 'ddim10' else ''}. PSNR of the mean MSE; changed: "
        "the region where the true goal differs from the current frame (frames without one are left out of it)."
    )
    md = [markdown_table("Goal generator quality on held-out frames", header, rows), note]
    for name, r in results["runs"].items():
        if r["guidance_sweep"]:
            srows = [[str(g["text_guidance"]), str(g["image_guidance"]), f"{g['full']['mse']:.0f}",
                      f"{g['full']['psnr']:.2f}", f"{g['full']['ssim']:.3f}", f"{g['changed']['psnr']:.2f}"]
                     for g in r["guidance_sweep"]]  # fmt: skip
            title = f"Guidance sweep: {name}, first {args.sweep_samples} frames"
            md += ["", markdown_table(title, ["text", "image", "MSE", "PSNR dB", "SSIM", "changed PSNR dB"], srows)]
    save(args.out, "\n".join(md), results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
