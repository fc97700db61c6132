"""`grmg viz`: a recorded episode in Rerun, in the layout of `grmg rollout`."""

from __future__ import annotations

import argparse

from grmg.commands.rerun_output import add_output_options, finish_output, open_output

_DESCRIPTION = """\
Show a recorded episode (.mcap) in Rerun with the layout of `grmg rollout`: both cameras, the true
static frame N steps ahead where a rollout shows the generated goal image, the ground-truth progress
(t+1)/length where a rollout shows the predicted one, the recorded actions, the end effector's path
and the episode's description. --save writes an .rrd file; without it (or with --serve) Rerun's web
viewer is served on 127.0.0.1 and its URL printed.
"""


def _cmd_viz(args: argparse.Namespace) -> int:
    from grmg.episodes import read_episode
    from grmg.episodes.errors import EpisodeError
    from grmg.goalgen.config import GoalGenConfig

    offset = args.goal_offset if args.goal_offset is not None else GoalGenConfig().goal_offset[0]
    if offset < 0:
        raise SystemExit(f"grmg viz: --goal-offset must be >= 0, got {offset}")
    try:
        episode = read_episode(args.episode, decode_images=False)
    except (EpisodeError, OSError, ValueError) as e:
        raise SystemExit(f"grmg viz: {e}") from None

    from grmg.viz import StepLogger, log_episode

    out = open_output(args, "grmg_episode", episode.meta.id)
    log_episode(StepLogger(out.rec), episode, offset)
    print(f"{len(episode)} steps of episode {episode.meta.id}")
    finish_output(out)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "viz",
        help="show a recorded episode in Rerun (the rollout layout, with ground truth)",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("episode", help="an episode file (.mcap)")
    p.add_argument(
        "--goal-offset", type=int, help="N: the goal frame is N steps ahead (default: the goal generator's, 7)"
    )
    add_output_options(p)
    p.set_defaults(func=_cmd_viz)
