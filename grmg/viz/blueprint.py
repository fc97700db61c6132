"""The default layout: what a rollout is about at a glance.

Top row: the static camera with, beside it, the goal image generated from it (for a recorded
episode: the true frame N steps ahead), the wrist camera, and the end effector's path in 3D with the
blocks. Bottom row: progress and the 7 action values over the ``step`` timeline, and the instruction
with the event log (subtask boundaries, goal regenerations, success).
"""

from __future__ import annotations

import rerun.blueprint as rrb

TIMELINE = "step"

# Entity paths, shared by the loggers and the blueprint (one place to rename them).
CAMERA = "camera"  # camera/static, camera/wrist
GOAL = "goal"  # goal/static: the goal image of the static camera
PROGRESS = "progress"  # progress/predicted, progress/true, progress/prompt
ACTION = "action"
WORLD = "world"  # world/ee, world/ee_path, world/blocks
INSTRUCTION = "instruction"
EVENTS = "events"


def default_blueprint() -> rrb.Blueprint:
    whole_history = rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
    )
    images = rrb.Horizontal(
        rrb.Spatial2DView(origin=f"{CAMERA}/static", name="static camera"),
        rrb.Spatial2DView(origin=f"{GOAL}/static", name="goal image (static)"),
        rrb.Spatial2DView(origin=f"{CAMERA}/wrist", name="wrist camera"),
        rrb.Spatial3DView(origin=WORLD, name="end effector path", time_ranges=[whole_history]),
    )
    curves = rrb.Horizontal(
        rrb.TimeSeriesView(origin=PROGRESS, name="progress", axis_y=rrb.ScalarAxis(range=(0.0, 1.0))),
        rrb.TimeSeriesView(origin=ACTION, name="action (EE-frame deltas, gripper)"),
        rrb.Vertical(
            rrb.TextDocumentView(origin=INSTRUCTION, name="instruction"),
            rrb.TextLogView(origin=EVENTS, name="events"),
            row_shares=[1, 3],
        ),
    )
    return rrb.Blueprint(rrb.Vertical(images, curves, row_shares=[3, 2]), collapse_panels=True)
