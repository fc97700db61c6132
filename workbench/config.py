"""The workbench's settings, from `grmg workbench`'s flags or a test."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class WorkbenchConfig:
    recordings: Path = Path("recordings")  # the episode folder it records into and browses
    host: str = "127.0.0.1"
    port: int = 8080  # 0 lets the OS pick a free port (tests, benchmarks)
    variant: str = "A"  # scene variant at start; the dropdown changes it
    image_size: int = 128  # camera images, as stored in the episodes
    control_hz: float = 10.0  # the controller's rate: one recorded frame per control step
    scene_hz: float = 50.0  # rate of interpolated 3D-view updates while the scene moves
    seed: int | None = None  # first reset's seed; None draws one
    # The Run policy panel's initial checkpoint fields: the checkpoints shipped with grmg (grmg.pretrained).
    policy: str = "default"
    goalgen: str = "default"
