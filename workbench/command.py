"""`grmg workbench`: registered into grmg's CLI through the `grmg.commands` entry point (pyproject.toml),
so that grmg never imports the workbench; heavy imports wait until the command runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from grmg.signals import sigterm_as_interrupt


def _run(args: argparse.Namespace) -> int:
    from grmg.sim.variants import get_variant
    from workbench.app import Workbench
    from workbench.config import WorkbenchConfig
    from workbench.server import PortInUseError

    sigterm_as_interrupt()  # stopping the service saves a running recording as interrupted, as Ctrl+C does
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


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "workbench",
        help="the browser workbench: teleoperate, record, label, browse and import episodes",
        description="Start the workbench's web server and print its URL. In the browser: drag the gizmo to move "
        "the arm, Record / Save / Discard episodes with or without an instruction, replay, relabel and delete "
        "them, upload text-labelled videos, and run a trained GR-MG agent (Run policy; Take over records a "
        "correction). Ctrl+C or SIGTERM stops it (a running recording is saved, marked interrupted).",
    )
    p.add_argument(
        "--recordings", default="recordings", help="episode folder to record into and browse (default recordings)"
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080, help="port to listen on (default 8080)")
    p.add_argument("--variant", default="A", help="scene variant A-D at start (default A; the app can change it)")
    p.add_argument(
        "--policy",
        default="default",
        help="the Run policy panel's policy checkpoint or run folder (default: 'default', the one shipped with grmg)",
    )
    p.add_argument("--goalgen", default="default", help="... and goal generator checkpoint (default: the shipped one)")
    p.set_defaults(func=_run)
