"""`grmg`: the command line of GR-MG Workbench.

Each subcommand is a small function over the library; heavy imports happen inside them so that
`grmg --help` and `grmg tasks` stay instant.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from grmg.commands import data, evaluate, rollout, train, viz

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering unless the user chose otherwise


def _cmd_tasks(args: argparse.Namespace) -> int:
    from grmg.sim.tasks import TASKS

    if args.json:
        print(json.dumps([t.to_json() for t in TASKS.values()], indent=1))
        return 0
    print(f"{len(TASKS)} tasks (name: training instructions)")
    for t in TASKS.values():
        print(f"  {t.name:30s} {' | '.join(t.instructions)}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import cv2

    from grmg.sim.env import EnvConfig, TabletopEnv
    from grmg.sim.variants import VARIANTS

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    variants = list(VARIANTS) if args.variant == "all" else [args.variant.upper()]
    for v in variants:
        env = TabletopEnv(EnvConfig(variant=v, image_size=args.size))
        obs = env.reset(args.seed)
        for cam, img in obs.images.items():
            path = out / f"variant_{v}_{cam}.png"
            cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            print(f"wrote {path}")
        env.close()
    return 0


def _cmd_workbench(args: argparse.Namespace) -> int:
    # The CLI entry point is the one place grmg reaches into the workbench package (never the library).
    from grmg.sim.variants import get_variant
    from workbench.app import Workbench
    from workbench.config import WorkbenchConfig
    from workbench.server import PortInUseError

    try:
        variant = get_variant(args.variant).name
    except ValueError as e:
        raise SystemExit(f"grmg workbench: {e}") from None
    config = WorkbenchConfig(
        recordings=Path(args.recordings), host=args.host, port=args.port, variant=variant, policy=args.policy,
        goalgen=args.goalgen,
    )  # fmt: skip
    try:
        bench = Workbench(config)
    except (PortInUseError, OSError) as e:  # a taken port; a recordings folder that cannot be made
        raise SystemExit(f"grmg workbench: {e}") from None
    bench.serve()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="grmg",
        description="GR-MG Workbench: collect, label and learn from partially-annotated robot data.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "workbench",
        help="the browser workbench: teleoperate, record, label, browse and import episodes",
        description="Start the workbench's web server and print its URL. In the browser: drag the gizmo to move "
        "the arm, Record / Save / Discard episodes with or without an instruction, replay, relabel and delete "
        "them, upload text-labelled videos, and run a trained GR-MG agent (Run policy; Take over records a "
        "correction). Ctrl+C stops it (a running recording is saved, marked interrupted).",
    )
    p.add_argument(
        "--recordings", default="recordings", help="episode folder to record into and browse (default recordings)"
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080, help="port to listen on (default 8080)")
    p.add_argument("--variant", default="A", help="scene variant A-D at start (default A; the app can change it)")
    p.add_argument(
        "--policy", default="runs/policy", help="the Run policy panel's policy checkpoint (default runs/policy)"
    )
    p.add_argument("--goalgen", default="runs/goalgen", help="... and goal generator checkpoint (default runs/goalgen)")
    p.set_defaults(func=_cmd_workbench)

    p = sub.add_parser("tasks", help="list the benchmark's tasks and their instructions")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_tasks)

    evaluate.register(sub)
    data.register(sub)
    train.register(sub)
    rollout.register(sub)
    viz.register(sub)

    p = sub.add_parser("render", help="render the static and wrist cameras of a scene variant to PNG")
    p.add_argument("--variant", default="all", help="A-D or all (default all)")
    p.add_argument("--seed", type=int, default=0, help="reset seed")
    p.add_argument("--size", type=int, default=256, help="image size in pixels")
    p.add_argument("--out", default="grmg-preview", help="output folder")
    p.set_defaults(func=_cmd_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
