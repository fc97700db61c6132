"""Seconds per goal image of the shipped goal generator at each sampling setting, on one CPU thread.

    python benchmarks/speed/goalgen_sampling_speed.py [--goalgen default] [--rounds 7] [--steps 1,2,3,4] [--out STEM]

Every setting of ``goalgen_sampling.few_step_settings``, the 10-step baseline, and the chosen setting
with the UNet in the default (contiguous) memory layout instead of channels-last, are loaded once
and then timed in interleaved rounds (one ``GoalGenerator.generate`` call of one 64 px frame per
setting per round, after a warm-up call), so that a load change on the machine hits every setting
alike. Each row gives the median wall time, the median CPU time of the thread (what the goal costs
when the core is not shared), and both as a ratio to the baseline's in the same rounds. The load
average is recorded before and after: on a shared machine the wall times are pessimistic.
Writes benchmarks/results/goalgen_sampling_speed.{md,json} unless --out says otherwise.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

from goalgen_sampling import BASELINE, Setting, few_step_settings, forwards_per_goal
from report import RESULTS, add_out_option, markdown_table, parse_args, save, settings

from grmg.goalgen import GoalGenerator
from grmg.pretrained import resolve

PROMPT = "open the drawer"


def time_once(gen: GoalGenerator, image: np.ndarray, seed: int) -> tuple[float, float]:
    wall, cpu = time.perf_counter(), time.thread_time()
    gen.generate(image, PROMPT, 0.3, seed=seed)
    return time.perf_counter() - wall, time.thread_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--goalgen", default="default", help="goal generator checkpoint (default: the shipped one)")
    parser.add_argument("--rounds", type=int, default=7, help="timed calls per setting (default 7)")
    parser.add_argument("--steps", default="1,2,3,4", help="step counts to try (default 1,2,3,4)")
    add_out_option(parser, RESULTS / "goalgen_sampling_speed")
    args = parse_args(parser, quick={"rounds": 3, "steps": "1,2,4"})
    torch.set_num_threads(1)
    shipped = GoalGenerator.from_checkpoint(resolve(args.goalgen, "goalgen"), device="cpu").config
    chosen = Setting(shipped.sampler, shipped.sample_steps, shipped.timestep_spacing, shipped.text_guidance,
                     shipped.image_guidance)  # fmt: skip
    grid = [BASELINE, *few_step_settings(tuple(int(s) for s in args.steps.split(",")))]
    gens = {(s.name, "channels-last"): s.load(args.goalgen) for s in grid}
    contiguous = chosen.load(args.goalgen)
    contiguous.model.to(memory_format=torch.contiguous_format)
    gens[(chosen.name, "contiguous")] = contiguous
    image = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    load_before = os.getloadavg()
    times: dict[tuple[str, str], list[tuple[float, float]]] = {k: [] for k in gens}
    for gen in gens.values():
        time_once(gen, image, 0)  # warm-up: prompt encoding, allocator
    for r in range(args.rounds):
        for key, gen in gens.items():
            times[key].append(time_once(gen, image, r + 1))
    load_after = os.getloadavg()

    def medians(key: tuple[str, str]) -> tuple[float, float]:
        return statistics.median(w for w, _ in times[key]), statistics.median(c for _, c in times[key])

    base_wall, base_cpu = medians((BASELINE.name, "channels-last"))
    rows, table = [], []
    for key, gen in gens.items():
        wall, cpu = medians(key)
        steps, batch = forwards_per_goal(gen)
        row = {"setting": key[0], "layout": key[1], "forwards": steps, "conditionings": batch, "wall_s": wall,
               "cpu_s": cpu, "wall_vs_baseline": wall / base_wall, "cpu_vs_baseline": cpu / base_cpu,
               "shipped": key[0] == chosen.name}  # fmt: skip
        rows.append(row)
        mark = " (shipped)" if row["shipped"] and key[1] == "channels-last" else ""
        table.append([key[0] + mark, key[1], f"{steps} x {batch}", f"{wall:.3f}", f"{cpu:.3f}",
                      f"{row['wall_vs_baseline']:.3f}", f"{row['cpu_vs_baseline']:.3f}"])  # fmt: skip
    headers = ["setting", "UNet layout", "forwards x batch", "wall s/goal", "CPU s/goal", "wall / baseline",
               "CPU / baseline"]  # fmt: skip
    title = f"Goal generator seconds per goal, one thread, 64 px, median of {args.rounds} interleaved calls"
    shared = max(load_before[0], load_after[0]) > (os.cpu_count() or 1)  # the 1-minute averages
    note = (
        f"Load average (1, 5, 15 min) {', '.join(f'{x:.1f}' for x in load_before)} before and "
        f"{', '.join(f'{x:.1f}' for x in load_after)} after, on {os.cpu_count()} cores"
        + (": the cores were shared, so wall times are pessimistic; " if shared else "; ")
        + "the thread's CPU time is close to what an unshared core takes. Baseline: "
        f"{BASELINE.name} (the setting shipped before few-step sampling), measured in the same rounds."
    )
    save(args.out, markdown_table(title, headers, table) + "\n" + note + "\n",
         {"settings": settings(args), "load_before": load_before, "load_after": load_after, "rows": rows})  # fmt: skip


if __name__ == "__main__":
    main()
