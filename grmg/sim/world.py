"""A structured snapshot of the scene, and the geometric facts that tasks are defined by.

Task predicates take :class:`WorldState` rather than raw ``qpos`` so that they can be tested on
states built by hand, and so that every consumer (tasks, expert, play, evaluation) agrees on what
"in the drawer" or "stacked" means.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from grmg.sim.scene import (
    BLOCK_HALF,
    DOOR_TRAVEL,
    DRAWER_DEPTH,
    DRAWER_FLOOR,
    DRAWER_HALF_WIDTH,
)
from grmg.sim.variants import Variant, get_variant

TABLE_Z = BLOCK_HALF  # block centre height when resting on the table
DRAWER_OPEN_Q = -0.10  # drawer counts as open at 10 cm out
DRAWER_CLOSED_Q = -0.02
DOOR_SIDE_Q = 0.06  # door counts as left/right past 6 cm from centre


@dataclass
class BlockState:
    pos: np.ndarray
    quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    held: bool = False  # touching both fingers


@dataclass
class WorldState:
    variant: str
    blocks: dict[str, BlockState]
    drawer: float = 0.0  # drawer joint: 0 closed, -DRAWER_TRAVEL fully open
    door: float = -DOOR_TRAVEL  # door joint: + is left (robot's view, +y), - is right
    button: float = 0.0
    light_on: bool = False
    ee_pos: np.ndarray = field(default_factory=lambda: np.array([0.45, 0.0, 0.3]))
    gripper: float = 0.08  # opening width (m)

    @property
    def layout(self) -> Variant:
        return get_variant(self.variant)


def drawer_interior(ws: WorldState) -> tuple[np.ndarray, np.ndarray]:
    """World-frame box (low, high) of the drawer's inside, following the drawer as it slides."""
    fx, fy = ws.layout.drawer_xy
    front = fx + ws.drawer
    low = np.array([front + 0.01, fy - DRAWER_HALF_WIDTH + 0.01, DRAWER_FLOOR])
    high = np.array([front + DRAWER_DEPTH - 0.01, fy + DRAWER_HALF_WIDTH - 0.01, DRAWER_FLOOR + 0.07])
    return low, high


def drawer_slots(ws: WorldState) -> list[np.ndarray]:
    """Four resting places for blocks in the part of the open drawer outside the cabinet: two
    across its width, two along its depth, far enough apart for a part-opened gripper."""
    fx, fy = ws.layout.drawer_xy
    front = fx + ws.drawer
    exposed = -ws.drawer  # how far the drawer sticks out of the cabinet
    xs = (front + 0.04, front + max(0.04, min(0.09, exposed - 0.035)))
    z = DRAWER_FLOOR + BLOCK_HALF
    return [np.array([x, fy + dy, z]) for x in xs for dy in (-0.035, 0.035)]


def in_drawer(ws: WorldState, color: str) -> bool:
    low, high = drawer_interior(ws)
    p = ws.blocks[color].pos
    return bool(np.all(p >= low) and np.all(p <= high))


def on_table(ws: WorldState, color: str) -> bool:
    b = ws.blocks[color]
    return abs(b.pos[2] - TABLE_Z) < 0.008 and not b.held and not in_drawer(ws, color)


def on_block(ws: WorldState, top: str, bottom: str) -> bool:
    """``top`` rests on ``bottom``: centred within 3 cm and one block height above."""
    a, b = ws.blocks[top].pos, ws.blocks[bottom].pos
    dz = a[2] - b[2]
    return (
        top != bottom and np.linalg.norm(a[:2] - b[:2]) < 0.03 and 2 * BLOCK_HALF - 0.006 < dz < 2 * BLOCK_HALF + 0.012
    )


def stacked_pairs(ws: WorldState) -> list[tuple[str, str]]:
    return [(t, b) for t in ws.blocks for b in ws.blocks if on_block(ws, t, b)]


def held_block(ws: WorldState) -> str | None:
    held = [c for c, b in ws.blocks.items() if b.held]
    return held[0] if held else None


def drawer_state(ws: WorldState) -> str:
    if ws.drawer <= DRAWER_OPEN_Q:
        return "open"
    return "closed" if ws.drawer >= DRAWER_CLOSED_Q else "middle"


def door_state(ws: WorldState) -> str:
    if ws.door >= DOOR_SIDE_Q:
        return "left"
    return "right" if ws.door <= -DOOR_SIDE_Q else "middle"
