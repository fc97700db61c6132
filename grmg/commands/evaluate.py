"""`grmg eval`: CALVIN-style chains or single tasks for an agent, or goal image quality of a goal generator."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from grmg.commands.agent_options import add_agent_options, add_goalgen_options, agent_factory, sampling_overrides
from grmg.sim.variants import HELD_OUT_VARIANT

if TYPE_CHECKING:
    from grmg.evaluation.goal_eval import GoalEvalReport

AGENTS = ["expert", "random", "replay", "grmg"]


def _make_agent_factory(args: argparse.Namespace):
    if args.agent == "expert":
        from grmg.sim.expert import ExpertAgent

        return ExpertAgent
    if args.agent == "random":
        from grmg.agents.baselines import RandomAgent

        return RandomAgent
    if args.agent == "replay":
        from grmg.agents.baselines import ReplayAgent

        return ReplayAgent
    if args.agent == "grmg":
        return agent_factory(args, "grmg eval")
    raise SystemExit(f"grmg eval: unknown agent {args.agent!r} (choose {', '.join(AGENTS)})")


def _task_names(text: str | None) -> list[str] | None:
    from grmg.sim.tasks import TASKS

    if text is None:
        return None
    names = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in names if t not in TASKS]
    if unknown or not names:
        raise SystemExit(f"grmg eval: unknown task(s) {unknown or text!r} in --tasks; valid tasks: {', '.join(TASKS)}")
    return names


def _cmd_eval(args: argparse.Namespace) -> int:
    if args.goal_images:
        return _cmd_goal_images(args)
    from grmg.agents.instructions import load_instructions
    from grmg.evaluation.chains import evaluate
    from grmg.evaluation.tasks import evaluate_tasks
    from grmg.sim.env import EnvConfig
    from grmg.sim.variants import get_variant

    try:
        get_variant(args.variant)
        instructions = load_instructions(args.instructions) if args.instructions else None
    except ValueError as e:
        raise SystemExit(f"grmg eval: {e}") from None
    tasks = _task_names(args.tasks)
    for flag, value, least in (
        ("--chains", args.chains, 1),
        ("--resets", args.resets, 1),
        ("--workers", args.workers, 1),
        ("--max-steps", args.max_steps, 1),
    ):
        if value < least:
            raise SystemExit(f"grmg eval: {flag} must be at least {least}, got {value}")
    make_agent = _make_agent_factory(args)
    learned = args.agent == "grmg"  # only a learned agent looks at the cameras: render for it alone
    env_config = EnvConfig(variant=args.variant.upper(), image_size=args.image_size, render=learned)
    common = {
        "variant": args.variant.upper(),
        "seed": args.seed,
        "tasks": tasks,
        "max_steps": args.max_steps,
        "instructions": instructions,
        "env_config": env_config,
        "progress": not args.quiet,
        "workers": args.workers,
    }
    if args.mode == "tasks":
        if args.rerun:
            raise SystemExit("grmg eval: --rerun records chains; it does not apply to --mode tasks")
        try:
            report = evaluate_tasks(make_agent, resets=args.resets, **common)
        except RuntimeError as e:
            raise SystemExit(f"grmg eval: {e}") from None
        return _print_report(args, report, make_agent if learned else None, "attempts")
    recorder = None
    if args.rerun:
        from grmg.viz import EvalRecorder

        recorder = EvalRecorder()
    try:
        report = evaluate(make_agent, chains=args.chains, observer=recorder, **common)
    except RuntimeError as e:  # e.g. no feasible chain of 5 among the listed --tasks
        raise SystemExit(f"grmg eval: {e}") from None
    if recorder is not None:
        report.settings["rerun"] = str(recorder.merge(args.rerun, [r.seed for r in report.results]))
    return _print_report(args, report, make_agent if learned else None, "results")


def _print_report(args: argparse.Namespace, report, factory, details: str) -> int:
    """Settings, then the JSON file (--out), then the summary on stdout: JSON without the per-chain or
    per-attempt ``details`` (--json), or the table."""
    if factory is not None:
        report.settings["agent"] = factory.describe()
    if args.instructions:
        report.settings["instructions_file"] = str(args.instructions)
    data = report.to_json()
    if args.out:
        Path(args.out).write_text(json.dumps(data, indent=1))
    if args.json:
        print(json.dumps({k: v for k, v in data.items() if k != details}, indent=1))
    else:
        print(report.table())
    return 0


def _cmd_goal_images(args: argparse.Namespace) -> int:
    if not args.goalgen or not args.data:
        raise SystemExit("grmg eval --goal-images needs --goalgen CKPT (or 'default') and --data DIR")
    from grmg.evaluation.goal_eval import GoalEvalSettings, evaluate_goal_images
    from grmg.goalgen import GoalGenerator
    from grmg.pretrained import resolve

    try:
        generator = GoalGenerator.from_checkpoint(resolve(args.goalgen, "goalgen"), **sampling_overrides(args))
        settings = GoalEvalSettings(samples=args.samples, split=args.split, seed=args.seed)
        report = evaluate_goal_images(generator, args.data, settings, progress=not args.quiet)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"grmg eval --goal-images: {e}") from None
    c = generator.config
    data = report.to_json() | {
        "settings": {
            "goalgen": str(args.goalgen),
            "data": str(args.data),
            "split": args.split,
            "samples": args.samples,
            "seed": args.seed,
            "sampler": c.sampler,
            "sample_steps": c.sample_steps,
            "timestep_spacing": c.timestep_spacing,
            "text_guidance": c.text_guidance,
            "image_guidance": c.image_guidance,
            "use_progress": c.use_progress,
        },
    }
    if args.out:
        Path(args.out).write_text(json.dumps(data, indent=1))
    if args.json:
        print(json.dumps(data, indent=1))
    else:
        print(goal_image_table(report, args.split))
    return 0


def goal_image_table(report: GoalEvalReport, split: str) -> str:
    """The text report: one row per goal source and region, with what each PSNR column averages."""
    rows = [f"{'goal images (' + split + ' episodes)':42} frames   MSE     PSNR*   PSNR**  SSIM   region share"]
    for name, scores in (("generated", report.generated), ("copy of the current frame", report.copy_current_frame)):
        for region, s in (("full frame", scores.full), ("changed region", scores.changed)):
            label = f"{name}, {region}"
            if s.n == 0:
                rows.append(f"{label:42} {0:6}   (no frame where the true goal differs from the current one)")
                continue
            rows.append(f"{label:42} {s.n:6}  {s.mse:6.1f}  {s.psnr:6.2f}  {s.psnr_per_frame_mean:6.2f}  "
                        f"{s.ssim:5.3f}  {s.pixel_fraction:5.3f}")  # fmt: skip
    rows.append(
        "PSNR* (dB): of the mean MSE over the frames; PSNR** (dB): mean of each frame's PSNR (a frame "
        "reproduced exactly counts as 100 dB). Changed region: pixels where any channel of the true goal "
        "differs from the current frame by more than 25 of 255, dilated by 5x5; frames with none are left out."
    )
    return "\n".join(rows)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="CALVIN-style chains or single tasks for an agent",
        description="--mode chains (default): run an agent through chains of 5 feasible tasks (each given "
        "only after the previous succeeded) and report the success rate of 1..5 tasks in a row and the "
        "average length. --mode tasks: every task (or the --tasks listed) alone from --resets feasible "
        "resets each (the expert makes a task feasible first, unrecorded), and the per-task rates and "
        "their mean (JSON keys per_task, mean_task_success).",
    )
    p.add_argument(
        "--agent",
        default="expert",
        choices=AGENTS,
        help="the scripted expert, the random floor, blind replay of an expert demonstration of the same "
        "task from another reset (open loop), or the GR-MG agent (--policy, --goalgen)",
    )
    p.add_argument("--mode", default="chains", choices=["chains", "tasks"], help="chains (default) or single tasks")
    p.add_argument("--resets", type=int, default=10, help="--mode tasks: resets per task, seed+0.. (default 10)")
    p.add_argument("--tasks", metavar="A,B,...", help="only these tasks (single tasks, or the tasks chains draw)")
    p.add_argument(
        "--variant", default=HELD_OUT_VARIANT, help=f"scene variant A-D (default {HELD_OUT_VARIANT}, the held-out one)"
    )
    p.add_argument("--chains", type=int, default=100, help="number of chains (default 100)")
    p.add_argument("--seed", type=int, default=0, help="first seed; chain i uses seed+i (default 0)")
    p.add_argument("--max-steps", type=int, default=150, help="control steps allowed per subtask (default 150 = 15 s)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")
    p.add_argument("--out", help="also write the full report with every chain to this JSON file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--instructions",
        help="JSON file {task name: text}: give the agent this text instead of each listed task's own "
        "phrasing (the paper's unseen-instructions setting)",
    )
    p.add_argument("--workers", type=int, default=1, help="chains in parallel processes; same result as 1 (default 1)")
    p.add_argument(
        "--rerun", metavar="OUT.rrd", help="also record every chain to this Rerun file (one recording per chain)"
    )
    add_agent_options(p, goalgen_options=False)
    g = p.add_argument_group("goal images (the paper's Table II)")
    g.add_argument(
        "--goal-images",
        action="store_true",
        help="score a goal generator instead of running chains: MSE, PSNR, SSIM on the full frame and on the region "
        "that changes, next to copying the current frame",
    )
    add_goalgen_options(g)  # --goalgen and the sampler overrides: also the GR-MG agent's
    g.add_argument("--data", help="recordings folder whose held-out episodes supply the true goal frames")
    g.add_argument("--samples", type=int, default=200, help="frames to generate goals for (default 200)")
    g.add_argument(
        "--split",
        default="heldout",
        choices=["heldout", "train", "all"],
        help="which episodes of --data (default heldout: the side of the id-hash split training left out; all for a "
        "folder of fresh episodes)",
    )
    p.set_defaults(func=_cmd_eval)
