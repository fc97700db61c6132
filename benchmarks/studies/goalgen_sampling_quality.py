"""Goal image quality of one goal generator at each few-step sampling setting, on fresh episodes.

    MUJOCO_GL=egl python benchmarks/studies/goalgen_sampling_quality.py --data DIR [--goalgen default] \
        [--split all] [--samples 160] [--steps 1,2,3,4] [--out benchmarks/results/goalgen_sampling_quality_D]

Every setting of ``goalgen_sampling.few_step_settings`` and the 10-step baseline is scored with
`grmg.evaluation.goal_eval` (the code behind `grmg eval --goal-images`) on the same frames of DIR,
on the full frame and on the changed region (pixels where any channel of the true goal differs from
the current frame by more than 25 of 255, dilated by 5x5), next to copying the current frame.
PSNR is the PSNR of the mean MSE over frames. DIR should hold episodes the generator never trained
on, e.g. `grmg data generate --out DIR --variants D --episodes 40 --seed 777`, scored with
``--split all``. The table gives each setting's margin over copying (dB, positive = better) on both
regions: the targets are >= 3 dB on the changed region and no worse than -1 dB on the full frame.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

from goalgen_sampling import BASELINE, few_step_settings, forwards_per_goal
from report import RESULTS, add_out_option, markdown_table, save, settings

from grmg.evaluation.goal_eval import GoalEvalSettings, evaluate_goal_images


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="recordings folder of fresh episodes")
    ap.add_argument("--goalgen", default="default", help="goal generator checkpoint (default: the shipped one)")
    ap.add_argument("--split", default="all", choices=["all", "heldout", "train"], help="episodes of --data")
    ap.add_argument("--samples", type=int, default=160, help="frames scored per setting (default 160)")
    ap.add_argument("--steps", default="1,2,3,4", help="step counts to try (default 1,2,3,4)")
    ap.add_argument("--data-command", default="", help="how --data was generated, for the table's note")
    add_out_option(ap, RESULTS / "goalgen_sampling_quality")
    args = ap.parse_args()
    torch.set_num_threads(1)

    eval_settings = GoalEvalSettings(samples=args.samples, split=args.split)
    grid = [BASELINE, *few_step_settings(tuple(int(s) for s in args.steps.split(",")))]
    runs, copy = [], None
    for setting in grid:
        gen = setting.load(args.goalgen)
        start = time.perf_counter()
        report = evaluate_goal_images(gen, args.data, eval_settings, progress=False)
        wall = time.perf_counter() - start
        copy = report.copy_current_frame
        steps, batch = forwards_per_goal(gen)
        runs.append({**setting.to_json(), "forwards": steps, "conditionings": batch, "eval_s": round(wall, 1),
                     "scores": report.generated.to_json()})  # fmt: skip
        g = report.generated
        print(f"{setting.name}: full {g.full.psnr:.2f} dB, changed {g.changed.psnr:.2f} dB ({wall:.0f} s)", flush=True)

    results = {"settings": settings(args) | {"data": Path(args.data).name}, "eval_seed": eval_settings.seed,
               "runs": runs, "copy_current_frame": copy.to_json()}  # fmt: skip
    save(args.out, render(results), results)
    return 0


def render(results: dict) -> str:
    """The Markdown table of a results dict (what main() saves as JSON)."""
    cf, cc = (results["copy_current_frame"][region] for region in ("full", "changed"))
    header = ["setting", "forwards x batch", "full MSE", "full PSNR", "full SSIM", "changed MSE", "changed PSNR",
              "changed SSIM", "vs copy, full dB", "vs copy, changed dB"]  # fmt: skip
    rows = []
    for r in [*results["runs"], {"name": "copy of the current frame", "scores": results["copy_current_frame"]}]:
        f, c = r["scores"]["full"], r["scores"]["changed"]
        cost = f"{r['forwards']} x {r['conditionings']}" if "forwards" in r else "-"
        rows.append([r["name"], cost, f"{f['mse']:.0f}", f"{f['psnr']:.2f}", f"{f['ssim']:.3f}", f"{c['mse']:.0f}",
                     f"{c['psnr']:.2f}", f"{c['ssim']:.3f}", f"{f['psnr'] - cf['psnr']:+.2f}",
                     f"{c['psnr'] - cc['psnr']:+.2f}"])  # fmt: skip
    s = results["settings"]
    made = f" (`{s['data_command']}`)" if s.get("data_command") else ""
    note = (
        f"{cf['n']} frames of `{s['data']}`{made}, split {s['split']}, {cc['n']} of them with a changed region "
        f"(on average {100 * cc['pixel_fraction']:.1f}% of their pixels). PSNR in dB of the mean MSE over frames; "
        f"SSIM on the changed region is the SSIM map's mean over its pixels. Goal generator `{s['goalgen']}`, "
        f"noise seed {results['eval_seed']} + batch index, as `grmg eval --goal-images` uses.\n"
    )
    return markdown_table("Goal images per sampling setting: full frame and changed region", header, rows) + "\n" + note


if __name__ == "__main__":
    raise SystemExit(main())
