"""Text encoder speed: milliseconds per batch of prompts through the frozen MiniLM (cache cleared
before every repetition) against the same batch served from the per-process cache, plus the
one-off model load. Prompts are the benchmark's instructions with the goal generator's progress
sentence, as training sees them.

    python benchmarks/speed/text_encoder.py [--device cpu] [--repeats 5] [--threads 1 2] [--out STEM] [--quick]

Run once per torch thread count: on a shared, loaded 2-core machine two intra-op threads can be far
slower than one (each waits for a busy core), so the figure depends on what else is running.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import torch
from report import add_out_option, markdown_table, parse_args, save, settings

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
    add_out_option(parser, None)
    args = parse_args(parser, quick={"repeats": 2})
    prompts = _prompts()
    encoder = TextEncoder(args.device)
    start = time.perf_counter()
    encoder.encode([""])
    load_ms = 1000 * (time.perf_counter() - start)
    print(f"device {encoder.device}, {len(prompts)} distinct prompts (instruction + progress sentence)")
    print(f"first call (import + load + encode 1): {load_ms:.0f} ms")
    rows = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        for size in (1, 8, 32, 128):
            batch = prompts[:size]
            uncached = _ms(lambda b=batch: encoder.encode(b), args.repeats, before=encoder.clear_cache)
            encoder.encode(batch)
            cached = _ms(lambda b=batch: encoder.encode(b), args.repeats)
            rows.append({"threads": threads, "batch": size, "uncached_ms": uncached, "cached_ms": cached})
    table = [[str(r["threads"]), str(r["batch"]), f"{r['uncached_ms']:.2f}", f"{r['cached_ms']:.3f}",
              f"{r['uncached_ms'] / r['cached_ms']:.0f}x"] for r in rows]  # fmt: skip
    headers = ["threads", "batch", "uncached ms", "cached ms", "speed-up"]
    md = markdown_table(f"Text encoder (MiniLM) on {encoder.device}", headers, table)
    data = {"settings": settings(args), "device": str(encoder.device), "prompts": len(prompts)}
    save(args.out, md, data | {"first_call_ms": load_ms, "rows": rows})


if __name__ == "__main__":
    main()
