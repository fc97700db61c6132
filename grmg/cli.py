"""`grmg`: the command line of GR-MG Workbench.

Each subcommand is a small function over the library; heavy imports happen inside them so that
`grmg --help` and `grmg tasks` stay instant.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path

from grmg.commands import data, evaluate, rollout, train, viz

os.environ.setdefault("MUJOCO_GL", "egl")

# Packages that build on grmg add subcommands through this entry-point group (pyproject.toml), so the
# library never imports them: the arrow runs workbench -> grmg only.
PLUGIN_GROUP = "grmg.commands"  # headless rendering unless the user chose otherwise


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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="grmg",
        description="GR-MG Workbench: collect, label and learn from partially-annotated robot data.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("tasks", help="list the benchmark's tasks and their instructions")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_tasks)

    evaluate.register(sub)
    data.register(sub)
    train.register(sub)
    rollout.register(sub)
    viz.register(sub)
    for plugin in entry_points(group=PLUGIN_GROUP):  # e.g. `grmg workbench`, from the workbench package
        plugin.load()(sub)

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
