"""`grmg data generate`: scripted demonstrations and play into a recordings folder (grmg/generation.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from grmg.signals import sigterm_as_interrupt

_DESCRIPTION = """\
Write scripted-expert episodes into DIR, one MCAP file each (recordings/README.md).

Each episode is one task from a random reset; setup the task needs (e.g. stacking before
unstacking) runs first and is not recorded. Tasks and variants cycle so that N episodes cover them
evenly; every episode's seed is stored, and the same --seed regenerates the same episodes. Failed
demonstrations are retried with the next seed and not written, unless --keep-failures.

  --annotation full       actions and an instruction (one of the task's phrasings)   [arm default]
  --annotation no_text    actions, no instruction
  --annotation no_action  images and instruction, no actions                         [hand: the only one]
  --play                  long unlabelled episodes, several tasks chained (no_text, source play)
  --chains                N evaluation-style chains of --chain-length feasible tasks from a reset,
                          each task written as its own labelled episode (full, source play) that
                          starts where the previous task ended; a chain stops at a failed task
  --embodiment hand       a floating gripper with no arm doing the same tasks: the stand-in for
                          human videos, so it stores no actions

Episodes already in DIR with the same seed, task, variant, annotation, embodiment and source (from
an earlier run with the same --seed) are skipped, not written twice: running again with a larger
--episodes adds only the new ones. At the end it prints the episodes and frames written, the frames
per second (wall time) and how many were skipped.
"""


def _names(text: str) -> tuple[str, ...]:
    return tuple(part.strip() for part in text.split(",") if part.strip())


def _cmd_generate(args: argparse.Namespace) -> int:
    from grmg.generation import GenerateConfig, policy_recipe
    from grmg.sim.tasks import TASKS
    from grmg.sim.variants import TRAIN_VARIANTS

    if args.recipe:
        if args.episodes is not None:
            raise SystemExit("grmg data generate: --recipe sets the episode counts; drop --episodes")
        configs = policy_recipe(args.out, args.seed, args.image_size)
    elif args.episodes is None:
        raise SystemExit("grmg data generate: give --episodes N (or --recipe policy)")
    else:
        configs = [
            GenerateConfig(
                out=args.out,
                episodes=args.episodes,
                tasks=_names(args.tasks) if args.tasks is not None else tuple(TASKS),
                variants=_names(args.variants) if args.variants is not None else TRAIN_VARIANTS,
                annotation=args.annotation,
                play=args.play,
                play_tasks=args.play_tasks,
                chains=args.chains,
                chain_length=args.chain_length,
                embodiment=args.embodiment,
                seed=args.seed,
                image_size=args.image_size,
                keep_failures=args.keep_failures,
                max_steps=args.max_steps,
                action_noise=args.action_noise,
            )
        ]
    for config in configs:
        code = _run_generate(config, args.quiet)
        if code:
            return code
    return 0


def _run_generate(config, quiet: bool) -> int:
    from tqdm import tqdm

    from grmg.generation import GenerationError, generate

    try:
        config = config.resolved()
    except ValueError as e:
        raise SystemExit(f"grmg data generate: {e}") from None
    unit = "chain" if config.chains else "episode"
    desc = f"generate {config.embodiment} {config.annotation}"
    bar = tqdm(total=config.episodes, desc=desc, unit=unit, disable=quiet)

    def progress(report) -> None:
        bar.update(report.done - bar.n)
        bar.set_postfix(
            episodes=report.episodes, frames=report.frames, failed=report.failures_discarded, skipped=report.skipped
        )

    sigterm_as_interrupt()  # a stopped job discards the episode in progress, as Ctrl+C does
    try:
        report = generate(config, on_episode=progress)
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted: episodes written so far are complete in {config.out}; the one in progress was discarded")
        return 130
    except GenerationError as e:
        bar.close()
        raise SystemExit(f"grmg data generate: {e}") from None
    bar.close()
    print(
        f"wrote {report.episodes} episodes, {report.frames} frames to {config.out} in {report.wall_s:.1f} s: "
        f"{report.frames_per_s:.1f} frames/s"
    )
    if report.skipped:
        print(f"skipped {report.skipped} episodes already in {config.out} (same --seed)")
    skipped = f"{report.failures_discarded} failed demonstrations, {report.setups_infeasible} infeasible setups"
    print(f"not written: {skipped}")
    return 0


def register(data_sub: argparse._SubParsersAction) -> None:
    p = data_sub.add_parser(
        "generate",
        help="write scripted expert demonstrations or play episodes",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="recordings folder to write into")
    p.add_argument("--episodes", type=int, metavar="N", help="number of episodes to write (of chains with --chains)")
    p.add_argument(
        "--recipe",
        choices=["policy"],
        help="policy: the shipped policy's training set in one command (all 20 "
        "tasks, at least ~100 demonstrations each over A-C: 50 per task from resets, 210 chains, more pushes and "
        "placings; --seed shifts it, default 0)",
    )
    p.add_argument("--tasks", metavar="A,B,...", help="comma-separated task names (default: all; see `grmg tasks`)")
    p.add_argument("--variants", metavar="A,B,C", help="comma-separated scene variants (default: A,B,C, D held out)")
    p.add_argument("--annotation", choices=["full", "no_text", "no_action"], help="what each episode keeps (above)")
    p.add_argument("--play", action="store_true", help="unlabelled play episodes of several chained tasks")
    p.add_argument("--play-tasks", type=int, default=6, metavar="K", help="tasks per play episode (default 6)")
    p.add_argument("--chains", action="store_true", help="evaluation-style chains, one labelled episode per task")
    p.add_argument("--chain-length", type=int, default=5, metavar="K", help="tasks per chain (default 5)")
    p.add_argument("--embodiment", choices=["arm", "hand"], default="arm", help="robot body (default arm)")
    p.add_argument("--seed", type=int, default=0, help="base seed; the same seed gives the same episodes (default 0)")
    p.add_argument("--image-size", type=int, default=128, metavar="PX", help="camera image size (default 128)")
    p.add_argument("--keep-failures", action="store_true", help="also write failed demonstrations (success=false)")
    p.add_argument("--max-steps", type=int, default=150, metavar="N", help="control steps per task (default 150)")
    p.add_argument(
        "--action-noise",
        type=float,
        default=0.0,
        metavar="M",
        help="correlated noise (m per step) added to what the arm executes while the expert's own actions are "
        "recorded, so the demonstrations show recoveries (DART; default 0)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_generate)
