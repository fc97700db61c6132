"""`grmg train goalgen`: train the progress-guided goal image generator from a recordings folder."""

from __future__ import annotations

import argparse
from pathlib import Path


def _run(args: argparse.Namespace) -> int:
    from grmg.commands.fit import fit_or_exit
    from grmg.datasets import Selection, default_cache_dir
    from grmg.goalgen.config import get_config
    from grmg.goalgen.train_task import TRAIN_PRESETS, GoalGenTask
    from grmg.pretrained import resolve
    from grmg.train.flags import config_from_args

    data = Path(args.data)
    if not data.is_dir():
        raise SystemExit(f"grmg train goalgen: --data {data} is not a folder")
    try:
        config = get_config(args.config, use_progress=not args.no_progress).with_settings(args.set or [])
        variants = tuple(v.strip().upper() for v in args.variants.split(",")) if args.variants else None
        selection = Selection(variants=variants, holdout=args.holdout)
        train_config = config_from_args(args, TRAIN_PRESETS[args.config])
    except ValueError as e:
        raise SystemExit(f"grmg train goalgen: {e}") from None
    init = resolve(args.init, "goalgen") if args.init else None
    cache = None if args.no_cache else Path(args.cache or default_cache_dir(data))
    task = GoalGenTask(data, config, selection, cache, train_config.seed, not args.quiet, init)
    result = fit_or_exit("grmg train goalgen", task, train_config, args.out, args.resume, args.quiet)
    if result.rank == 0:
        print(f"trained to step {result.step}; checkpoint {result.checkpoint}")
    return 0


def register(train_sub: argparse._SubParsersAction) -> None:
    from grmg.train.flags import INIT_HELP, RESUME_HELP, add_config_flags

    p = train_sub.add_parser(
        "goalgen",
        help="the progress-guided goal image generator (diffusion image editing)",
        description="Train GR-MG's goal image generator on every episode with text (full and no_action) on the "
        "train side of the held-out split. Writes OUT/log.jsonl, OUT/checkpoints/step_*/ and OUT/samples/ "
        "(PNG grids and a Rerun recording of held-out current | generated | true goal images). "
        "Multi-GPU: torchrun --nproc_per_node N -m grmg.cli train goalgen ...",
    )
    p.add_argument("--data", required=True, help="recordings folder")
    p.add_argument("--out", required=True, help="run folder (refused if it holds checkpoints, unless --resume)")
    p.add_argument("--config", default="cpu", choices=["tiny", "cpu", "gpu"], help="model size (default cpu)")
    p.add_argument("--no-progress", action="store_true", help="ablation: prompts without the progress sentence")
    p.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="change one model field of --config (repeatable), e.g. --set sampler_timestep_share=0.5",
    )
    p.add_argument("--init", metavar="CKPT", help=INIT_HELP)
    p.add_argument("--resume", action="store_true", help=RESUME_HELP)
    p.add_argument("--variants", help="comma-separated scene variants to train on (default: all in the folder)")
    p.add_argument("--holdout", type=float, default=0.1, help="fraction of episodes held out by id (default 0.1)")
    p.add_argument("--cache", help="decoded-frame cache folder (default DATA/.cache/frames)")
    p.add_argument("--no-cache", action="store_true", help="decode JPEGs on every access instead")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_config_flags(p, presets=True)
    p.set_defaults(func=_run)
