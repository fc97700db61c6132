"""The GR-MG agent's command-line options, shared by `grmg eval --agent grmg` and `grmg rollout`."""

from __future__ import annotations

import argparse
import sys

from grmg.goalgen.config import TIMESTEP_SPACINGS


def add_goalgen_options(g: argparse._ArgumentGroup) -> None:
    """The goal generator's checkpoint and sampler overrides (`grmg eval` shares them with --goal-images)."""
    g.add_argument(
        "--goalgen",
        help="goal generator checkpoint or run folder, or 'default' (the shipped one, used when neither --policy "
        "nor --goalgen is given); not needed by a --no-goal-image policy",
    )
    g.add_argument("--sampler", choices=["ddim", "dpm"], help="override the goal generator's sampler")
    g.add_argument(
        "--sample-steps", type=int, help="override the goal generator's denoiser evaluations per goal (sampler steps)"
    )
    g.add_argument(
        "--timestep-spacing",
        choices=list(TIMESTEP_SPACINGS),
        help="override where the sampler steps sit on the training timesteps ('trailing' starts at pure noise)",
    )
    g.add_argument("--text-guidance", type=float, help="override the goal generator's text guidance scale")
    g.add_argument("--image-guidance", type=float, help="override the goal generator's image guidance scale")


def sampling_overrides(args: argparse.Namespace) -> dict:
    """The sampler flags given, as ``GoalGenerator.from_checkpoint`` overrides."""
    names = ("sampler", "sample_steps", "timestep_spacing", "text_guidance", "image_guidance")
    return {k: getattr(args, k) for k in names if getattr(args, k) is not None}


def add_agent_options(p: argparse.ArgumentParser, goalgen_options: bool = True) -> None:
    g = p.add_argument_group("GR-MG agent")
    g.add_argument(
        "--policy",
        help="policy checkpoint folder or run folder (its newest checkpoint), or 'default': the checkpoint shipped "
        "with grmg (grmg/pretrained/default/MODEL_CARD.md), used when omitted",
    )
    if goalgen_options:
        add_goalgen_options(g)
    g.add_argument(
        "--regenerate-every",
        type=int,
        help="n: regenerate the goal image every n control steps, 1 <= n < N (default N-1; N is the goal "
        "generator's goal offset, 7 steps = 0.7 s by default); 0: one goal per subtask, never regenerated",
    )
    g.add_argument("--ensemble", action="store_true", help="ACT-style temporal ensembling of overlapping chunks")
    g.add_argument(
        "--goal-source",
        default="generated",
        choices=["generated", "oracle", "copy", "blank"],
        help="generated (GR-MG, default); oracle: the frame the scripted expert reaches from the same state; "
        "copy: the current frame; blank: a black image (what the goal image is worth)",
    )
    g.add_argument("--ensemble-decay", type=float, default=0.01, help="ACT's m in exp(-m i) (default 0.01)")
    g.add_argument(
        "--no-keypose-latch",
        dest="latch_keypose",
        action="store_false",
        help="a keypose-conditioned policy: feed its estimate of every step instead of holding the one made at "
        "the start of each gripper phase",
    )
    g.add_argument(
        "--image-size",
        type=int,
        default=128,
        help="rendered camera size, resized to each model's (default 128, the recorded size)",
    )
    g.add_argument("--device", default="cpu", help="torch device for both models (default cpu)")
    g.add_argument("--torch-threads", type=int, default=1, help="torch threads per process (default 1)")


def agent_factory(args: argparse.Namespace, command: str):
    """The ``GRMGAgentFactory`` the options describe, its models loaded (so bad checkpoints fail now)."""
    from grmg.agents.factory import GRMGAgentFactory
    from grmg.agents.grmg_agent import GRMGSettings

    policy, goalgen = args.policy, args.goalgen
    if not policy:
        policy, goalgen = "default", goalgen or "default"
        print(  # stderr: stdout is for results (`grmg eval --json` pipes it)
            f"{command}: no --policy given; using the shipped default checkpoints (grmg/pretrained/default)",
            file=sys.stderr,
        )
    settings = GRMGSettings(
        regenerate_every=args.regenerate_every,
        temporal_ensemble=args.ensemble,
        ensemble_decay=args.ensemble_decay,
        goal_source=args.goal_source,
        seed=args.seed,
        latch_keypose=args.latch_keypose,
    )
    threads = args.torch_threads if args.torch_threads and args.torch_threads > 0 else None
    factory = GRMGAgentFactory(policy, goalgen, settings, args.device, threads, sampling_overrides(args))
    try:
        factory(args.seed)  # loads the models; bad checkpoints or settings fail before any chain runs
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"{command}: {e}") from None
    return factory
