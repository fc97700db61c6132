"""Frames per second that `grmg data generate` writes, for the arm and the hand, and where the time goes.

    python benchmarks/speed/data_generate.py [--episodes 20] [--image-size 128] [--embodiments arm,hand]
        [--out STEM] [--quick]

Each embodiment writes ``--episodes`` expert episodes (one per task, cycling over variants A-C)
into a temporary folder. The time is split into rendering both cameras, encoding + writing (JPEG,
MCAP, fsyncs, the atomic rename) and the rest: physics, IK, the expert and the unrecorded setup
tasks, plus building one scene per variant. Prints a table and writes it to benchmarks/results/.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

from report import RESULTS, add_out_option, parse_args, save, settings

from grmg.generation import GenerateConfig, generate


def measure(embodiment: str, episodes: int, image_size: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as folder:
        report = generate(GenerateConfig(Path(folder), episodes, embodiment=embodiment, image_size=image_size))
        size_mb = sum(p.stat().st_size for p in report.paths) / 1e6
    t = report.timing
    return {
        "episodes": report.episodes,
        "frames": report.frames,
        "wall_s": report.wall_s,
        "frames_per_s": report.frames_per_s,
        "render_s": t.render_s,
        "write_s": t.write_s,
        "sim_s": report.wall_s - t.render_s - t.write_s,
        "kb_per_frame": 1000 * size_mb / report.frames,
        "failures_discarded": report.failures_discarded,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20, help="episodes per embodiment (default 20)")
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--embodiments", default="arm,hand")
    add_out_option(parser, RESULTS / "data_generate")
    args = parse_args(parser, quick={"episodes": 10})
    rows = {e: measure(e, args.episodes, args.image_size) for e in args.embodiments.split(",")}
    lines = [
        f"# grmg data generate: frames written per second ({args.image_size} px, two cameras)\n",
        "| embodiment | episodes | frames | wall s | frames/s | sim % | render % | encode+write % | kB/frame |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        share = {k: 100 * r[k] / r["wall_s"] for k in ("sim_s", "render_s", "write_s")}
        lines.append(
            f"| {name} | {r['episodes']} | {r['frames']} | {r['wall_s']:.1f} | {r['frames_per_s']:.1f} | "
            f"{share['sim_s']:.0f} | {share['render_s']:.0f} | {share['write_s']:.0f} | {r['kb_per_frame']:.1f} |"
        )
    md = "\n".join(lines) + "\n\nsim = physics, IK, expert and unrecorded setup steps, scene construction.\n"
    save(args.out, md, {"settings": settings(args), "image_size": args.image_size, "rows": rows})


if __name__ == "__main__":
    main()
