"""`grmg train policy`: the GR-MG policy on the shared training loop (grmg/policy/train_task.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

_DESCRIPTION = """\
Train the multi-modal goal-conditioned policy on the episodes of a recordings folder.

  --stage video      every episode with frames, no_action videos (hand, imported) included: the
                     future-frame and progress objectives only (state and actions zeroed, the action
                     loss masked out); pretrain or finetune then start from it with --init
  --stage pretrain   every episode with actions (full and no_text; no_text ones get the null text)
  --stage finetune   only fully-annotated episodes; start it from a pretrained run with --init
  --stage locator    only fully-annotated episodes, training only a locator (--set locator_size=128)
                     on the trained policy --init, whose other weights stay frozen (3000 steps at
                     lr 3e-3 unless --steps / --lr say otherwise)

Each sample is a window of h steps (both cameras, the state, the next k actions) with a goal image
that is a real frame 1-25 steps after the window. --fraction 0.1 keeps the first 10% of each task's
fully-annotated episodes (the paper's data-scarcity setting). --no-text and --no-goal-image are the
paper's ablations (goal image only; text only, GR-1-like). --set generated_goals=0.5 gives half
the windows the goal that a goal generator (--goalgen, default the shipped one) makes from a frame
just before them, as in closed loop, instead of the real future frame. --set FIELD=VALUE changes one field of the
model size (grmg/policy/config.py), for a sweep: --set history=6 --set w_gripper=0.3.

The run folder OUT gets log.jsonl and checkpoints/step_*/ (config.json, model.safetensors with the
EMA weights, train_state/); --resume continues its newest intact checkpoint. The main settings of the
shared loop are flags (--steps, --batch-size, --lr, --device, ...); their defaults depend on --config.
Under torchrun the same command trains with DistributedDataParallel.
"""


def _names(text: str | None) -> tuple[str, ...] | None:
    return tuple(p.strip().upper() for p in text.split(",") if p.strip()) if text else None


def _goal_generator(name: str):  # -> GoalGenerator, imported lazily like the rest of torch
    from grmg.goalgen import GoalGenerator
    from grmg.pretrained import resolve

    return GoalGenerator.from_checkpoint(resolve(name, "goalgen"))


def _cmd_train_policy(args: argparse.Namespace) -> int:
    from grmg.commands.fit import fit_or_exit
    from grmg.datasets import default_cache_dir
    from grmg.policy.config import get_config
    from grmg.policy.train_task import LOCATOR_TRAIN, TRAIN_PRESETS, PolicyTask
    from grmg.pretrained import resolve
    from grmg.train.flags import config_from_args

    if not args.data.is_dir():
        raise SystemExit(f"grmg train policy: --data {args.data} is not a folder")
    try:
        model = get_config(args.config).with_settings(args.set or [])
        model = model.with_(use_text=not args.no_text, use_goal_image=not args.no_goal_image)
        train = config_from_args(args, LOCATOR_TRAIN if args.stage == "locator" else TRAIN_PRESETS[args.config])
        if args.goalgen and not model.generated_goals:
            raise ValueError("--goalgen makes the goals of --set generated_goals=P; without a share it is never used")
        goal_generator = _goal_generator(args.goalgen or "default") if model.generated_goals else None
        task = PolicyTask(
            data=args.data,
            config=model,
            stage=args.stage,
            fraction=args.fraction,
            variants=_names(args.variants),
            init=resolve(args.init, "policy") if args.init else None,
            cache_dir=args.cache or default_cache_dir(args.data),
            progress=not args.quiet,
            feature_jobs=args.feature_jobs,
            goal_generator=goal_generator,
        )
    except (TypeError, ValueError) as e:
        raise SystemExit(f"grmg train policy: {e}") from None
    result = fit_or_exit("grmg train policy", task, train, args.out, args.resume, args.quiet)
    if result.rank == 0:
        print(f"trained the policy ({args.config}, {args.stage}) to step {result.step}; checkpoint {result.checkpoint}")
    return 0


def register(models: argparse._SubParsersAction) -> None:
    from grmg.train.flags import INIT_HELP, RESUME_HELP, add_config_flags

    p = models.add_parser(
        "policy",
        help="train the goal-conditioned policy (video pretraining, pretrain on action data, finetune on labelled)",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--data", required=True, type=Path, metavar="DIR", help="recordings folder")
    p.add_argument("--out", required=True, type=Path, metavar="CKPT", help="run folder for the log and checkpoints")
    stages = ["video", "pretrain", "finetune", "locator"]
    p.add_argument(
        "--stage", choices=stages, default="pretrain", help="which data and objectives (above; default pretrain)"
    )
    p.add_argument("--init", metavar="CKPT", help=INIT_HELP)
    sizes = ["tiny", "tiny-lite0", "cpu", "cpu-vit", "gpu"]  # grmg.policy.config.CONFIGS (imports torch)
    p.add_argument(
        "--config",
        choices=sizes,
        default="cpu",
        help="model size (default cpu: frozen ImageNet backbone; cpu-vit: a "
        "ViT learnt from scratch; tiny, tiny-lite0: tests)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="change one model field of --config (repeatable), e.g. --set wrist_size=96 --set chunk=8",
    )
    p.add_argument(
        "--goalgen",
        metavar="CKPT",
        help="goal generator (checkpoint, run folder or default) whose goals train the share of windows "
        "that --set generated_goals=P asks for (default: the shipped one)",
    )
    p.add_argument("--fraction", type=float, default=1.0, help="share of each task's full episodes (default 1)")
    p.add_argument("--variants", metavar="A,B,C", help="scene variants to train on (default: all in the folder)")
    p.add_argument("--no-text", action="store_true", help="ablation: goal image only, the text is never seen")
    p.add_argument("--no-goal-image", action="store_true", help="ablation: text only (GR-1-like)")
    p.add_argument("--cache", type=Path, metavar="DIR", help="decoded-frame cache (default DATA/.cache/frames)")
    p.add_argument(
        "--feature-jobs",
        type=int,
        default=1,
        metavar="N",
        help="processes that compute the frozen backbone's feature cache before training (default 1; "
        "a fresh data folder fills in minutes with one per core)",
    )
    p.add_argument("--resume", action="store_true", help=RESUME_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_config_flags(p, presets=True)
    p.set_defaults(func=_cmd_train_policy)
