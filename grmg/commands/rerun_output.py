"""`--save OUT.rrd | --serve` for the commands that log to Rerun (`grmg rollout`, `grmg viz`).

Without --save the recording is served: Rerun's web viewer on 127.0.0.1, its URL printed, as the
workbench serves its own; a first run then shows something instead of asking where to put it.
"""

from __future__ import annotations

import argparse

from grmg.signals import sigterm_as_interrupt


def add_output_options(p: argparse.ArgumentParser) -> None:
    out = p.add_mutually_exclusive_group()
    out.add_argument(
        "--save", metavar="OUT.rrd", help="write the recording to this file (open it with `rerun OUT.rrd`)"
    )
    out.add_argument(
        "--serve", action="store_true", help="serve Rerun's web viewer on 127.0.0.1 and stream to it (the default)"
    )
    p.add_argument("--grpc-port", type=int, default=0, help="with --serve: the gRPC port (default: a free one)")
    p.add_argument("--web-port", type=int, default=0, help="with --serve: the web viewer's port (default: a free one)")


def open_output(args: argparse.Namespace, app: str, recording_id: str):
    """The recording (``grmg.viz.sinks.Output``): to --save's file, else served (--serve or neither
    flag) with the viewer's address printed. From here on SIGTERM stops the command as Ctrl+C does,
    taking the served viewer down with it."""
    from grmg.viz.sinks import open_output as open_sink

    sigterm_as_interrupt()
    out = open_sink(app, recording_id, args.save, args.grpc_port, args.web_port)
    if out.viewer is not None:
        print(f"Rerun web viewer: {out.viewer.web_url}", flush=True)
    return out


def finish_output(out) -> None:
    if out.viewer is None:
        out.finish()
        print(f"wrote {out.path}")
        return
    out.finish(serving_note="serving; press Ctrl-C to stop")
