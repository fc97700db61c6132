"""Text encoder speed: milliseconds per batch of prompts through the frozen MiniLM (cache cleared
before every repetition) against the same batch served from the per-process cache, plus the
one-off model load. Prompts are the benchmark's instructions with the goal generator's progress
sentence, as training sees them.

    python benchmarks/text_encoder.py [--device cpu] [--repeats 5] [--threads 1 2]

Run once per torch thread count: on a shared, loaded 2-core machine two intra-op threads can be far
slower than one (each waits for a busy core), so the figure depends on what else is running.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from grmg.text import TextEncoder


def _prompts() -> list[str]:
    from grmg.sim.tasks import TASKS

    return [f"{i} And {10 * b}% of the instruction has been completed." for t in TASKS.values() for i in t.instructions
            for b in range(10)]  # fmt: skip


def _ms(fn, repeats: int, before=None) -> float:
    times = []
    for _ in range(repeats):
        if before:
            before()
        start = time.perf_counter()
        fn()
        times.append(1000 * (time.perf_counter() - start))
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, nargs="+", default=[torch.get_num_threads()])
    args = parser.parse_args()
    prompts = _prompts()
    encoder = TextEncoder(args.device)
    start = time.perf_counter()
    encoder.encode([""])
    print(f"device {encoder.device}, {len(prompts)} distinct prompts (instruction + progress sentence)")
    print(f"first call (import + load + encode 1): {1000 * (time.perf_counter() - start):.0f} ms")
    print(f"{'threads':>7} {'batch':>6} {'uncached ms':>12} {'cached ms':>10} {'speed-up':>9}")
    for threads in args.threads:
        torch.set_num_threads(threads)
        for size in (1, 8, 32, 128):
            batch = prompts[:size]
            uncached = _ms(lambda b=batch: encoder.encode(b), args.repeats, before=encoder.clear_cache)
            encoder.encode(batch)
            cached = _ms(lambda b=batch: encoder.encode(b), args.repeats)
            print(f"{threads:>7} {size:>6} {uncached:>12.2f} {cached:>10.3f} {uncached / cached:>8.0f}x")


if __name__ == "__main__":
    main()
