"""Samples per second of the two training datasets, decoding JPEGs on access vs the frame cache.

    python benchmarks/speed/dataset_speed.py [--data DIR] [--episodes 20] [--image-size 64] [--samples 400]
        [--out STEM] [--quick]

Without ``--data`` it first writes ``--episodes`` expert episodes (128 px, variants A-C) into a
temporary folder with ``grmg data generate``'s library call. Each dataset is read in a random
order (the order training uses) without a cache and with a warm cache; the time to build the cache
is printed separately. Both runs happen in this process, one after the other, so the ratio compares
like with like. Writes benchmarks/results/dataset_speed.{md,json} unless --out says otherwise.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
from report import RESULTS, add_out_option, markdown_table, parse_args, save, settings

from grmg.datasets import GoalGenDataConfig, GoalGenDataset, PolicyDataConfig, PolicyDataset
from grmg.generation import GenerateConfig, generate


def rate(dataset, samples: int, seed: int = 0) -> float:
    order = np.random.default_rng(seed).integers(0, len(dataset), samples)
    t0 = time.perf_counter()
    for i in order:
        dataset[int(i)]
    return samples / (time.perf_counter() - t0)


def measure(data: Path, image_size: int, samples: int) -> dict:
    rows = {}
    specs = {
        "goalgen": (GoalGenDataset, GoalGenDataConfig(image_size=image_size)),
        "policy (h=10)": (PolicyDataset, PolicyDataConfig(image_size=image_size)),
    }
    with tempfile.TemporaryDirectory() as cache:
        for name, (cls, cfg) in specs.items():
            plain = cls.from_folder(data, config=cfg)
            t0 = time.perf_counter()
            cached = cls.from_folder(data, config=cfg, cache_dir=cache)
            build_s = time.perf_counter() - t0
            no_cache, with_cache = rate(plain, samples), rate(cached, samples)
            rows[name] = {
                "samples_in_dataset": len(plain),
                "no_cache_per_s": no_cache,
                "cache_per_s": with_cache,
                "speedup": with_cache / no_cache,
                "cache_build_s": build_s,
            }
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, help="an existing recordings folder (default: generate one)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes to generate without --data")
    parser.add_argument("--image-size", type=int, default=64, help="dataset image size (default 64, the cpu configs)")
    parser.add_argument("--samples", type=int, default=400, help="samples read per measurement")
    add_out_option(parser, RESULTS / "dataset_speed")
    args = parse_args(parser, quick={"episodes": 10, "samples": 200})
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            data = Path(tmp)
            generate(GenerateConfig(data, args.episodes))
        rows = measure(data, args.image_size, args.samples)
    table = [
        [name, str(r["samples_in_dataset"]), f"{r['no_cache_per_s']:.0f}", f"{r['cache_per_s']:.0f}",
         f"{r['speedup']:.1f}x", f"{r['cache_build_s']:.2f}"]
        for name, r in rows.items()
    ]  # fmt: skip
    title = f"Dataset samples/s, JPEG decoding vs frame cache ({args.image_size} px, {args.samples} random samples)"
    headers = ["dataset", "samples", "no cache /s", "cache /s", "speedup", "cache build s"]
    save(args.out, markdown_table(title, headers, table), {"settings": settings(args), "rows": rows})


if __name__ == "__main__":
    main()
