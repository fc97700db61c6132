"""The task registry: names, instruction phrasings, success predicates, preconditions, effects.

Two levels, as in CALVIN. *Physical* success is a predicate over the simulator's
:class:`~grmg.sim.world.WorldState` at the start of the subtask and now. *Symbolic* facts
(:class:`Facts`: drawer open, lamp on, where each block is) carry a precondition and an effect per
task, so that chains of feasible tasks can be sampled before a single step is simulated, and the
next task of a chain is only ever one that the previous one makes possible.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from grmg.sim.scene import BLOCK_COLORS
from grmg.sim.world import (
    WorldState,
    door_state,
    drawer_state,
    held_block,
    in_drawer,
    on_table,
    stacked_pairs,
)

PUSH_DISTANCE = 0.10  # the expert pushes this far; success needs PUSH_SUCCESS
PUSH_SUCCESS = 0.07
PUSH_Y_LIMIT = 0.17  # |y| of a pushed block and of the pusher: clear of the furniture at the sides
PUSHER_OFFSET = 0.055  # the closed fingers start this far behind the block's centre
LIFT_HEIGHT = 0.05


@dataclass
class Facts:
    """Symbolic scene state. ``blocks`` maps colour -> (where, xy); where is one of ``table``,
    ``drawer``, ``held``, ``stack`` (part of a stack), ``other`` (fallen, tilted: unusable).
    ``xy`` is known for table blocks until a task moves them in a way facts cannot predict."""

    drawer: str
    door: str
    light_on: bool
    blocks: dict[str, tuple[str, tuple[float, float] | None]]

    def where(self, color: str) -> str:
        return self.blocks[color][0]

    def holding(self) -> str | None:
        held = [c for c, (w, _) in self.blocks.items() if w == "held"]
        return held[0] if held else None

    def stacked(self) -> bool:
        return any(w == "stack" for w, _ in self.blocks.values())

    def table_blocks(self) -> list[str]:
        return [c for c, (w, _) in self.blocks.items() if w == "table"]

    def with_blocks(self, **changes: tuple[str, tuple[float, float] | None]) -> Facts:
        blocks = dict(self.blocks)
        blocks.update(changes)
        return dataclasses.replace(self, blocks=blocks)


def facts_from_world(ws: WorldState) -> Facts:
    in_stack = {c for pair in stacked_pairs(ws) for c in pair}
    blocks: dict[str, tuple[str, tuple[float, float] | None]] = {}
    for color, b in ws.blocks.items():
        if b.held:
            blocks[color] = ("held", None)
        elif in_drawer(ws, color):
            blocks[color] = ("drawer", None)
        elif color in in_stack:
            blocks[color] = ("stack", None)
        elif on_table(ws, color):
            blocks[color] = ("table", (float(b.pos[0]), float(b.pos[1])))
        else:
            blocks[color] = ("other", None)
    return Facts(drawer=drawer_state(ws), door=door_state(ws), light_on=ws.light_on, blocks=blocks)


@dataclass(frozen=True)
class Task:
    name: str
    instructions: tuple[str, ...]
    success: Callable[[WorldState, WorldState], bool]  # (state at subtask start, state now)
    precondition: Callable[[Facts], bool]
    effect: Callable[[Facts], Facts]
    color: str | None = None  # the block the task is about, if any
    direction: int = 0  # +1 left (+y), -1 right (-y) for pushes and the door

    def to_json(self) -> dict:
        return {"name": self.name, "instructions": list(self.instructions), "block": self.color}


def _hands_free(f: Facts) -> bool:
    return f.holding() is None


# ---------------------------------------------------------------------------- articulated objects
def _drawer_tasks() -> list[Task]:
    return [
        Task(
            "open_drawer",
            ("open the drawer", "pull the drawer open", "slide the drawer out"),
            success=lambda s, w: drawer_state(w) == "open",
            precondition=lambda f: _hands_free(f) and f.drawer != "open",
            effect=lambda f: dataclasses.replace(f, drawer="open"),
        ),
        Task(
            "close_drawer",
            ("close the drawer", "push the drawer shut", "slide the drawer back in"),
            success=lambda s, w: drawer_state(w) == "closed",
            precondition=lambda f: _hands_free(f) and f.drawer != "closed",
            effect=lambda f: dataclasses.replace(f, drawer="closed"),
        ),
    ]


def _door_tasks() -> list[Task]:
    tasks = []
    for side, sign in (("left", 1), ("right", -1)):
        tasks.append(
            Task(
                f"slide_door_{side}",
                (f"slide the door to the {side}", f"push the sliding door {side}", f"move the door to the {side} side"),
                success=lambda s, w, side=side: door_state(w) == side,
                precondition=lambda f, side=side: _hands_free(f) and f.door != side,
                effect=lambda f, side=side: dataclasses.replace(f, door=side),
                direction=sign,
            )
        )
    return tasks


def _light_tasks() -> list[Task]:
    return [
        Task(
            "turn_on_light",
            ("turn on the light", "press the button to switch the light on", "switch on the lamp"),
            success=lambda s, w: w.light_on,
            precondition=lambda f: _hands_free(f) and not f.light_on,
            effect=lambda f: dataclasses.replace(f, light_on=True),
        ),
        Task(
            "turn_off_light",
            ("turn off the light", "press the button to switch the light off", "switch off the lamp"),
            success=lambda s, w: not w.light_on,
            precondition=lambda f: _hands_free(f) and f.light_on,
            effect=lambda f: dataclasses.replace(f, light_on=False),
        ),
    ]


# ---------------------------------------------------------------------------- blocks
def _free_table_block(f: Facts, color: str) -> bool:
    return _hands_free(f) and not f.stacked() and f.where(color) == "table"


def _push_room(f: Facts, color: str, sign: int) -> bool:
    """Room to push ``color`` by PUSH_DISTANCE towards ``sign`` and for the gripper behind it."""
    if not _free_table_block(f, color):
        return False
    xy = f.blocks[color][1]
    if xy is None or max(abs(xy[1] + sign * PUSH_DISTANCE), abs(xy[1] - sign * PUSHER_OFFSET)) > PUSH_Y_LIMIT:
        return False
    for other in f.table_blocks():
        oxy = f.blocks[other][1]
        if other == color or oxy is None:
            continue
        dy = (oxy[1] - xy[1]) * sign
        if abs(oxy[0] - xy[0]) < 0.07 and -0.1 < dy < PUSH_DISTANCE + 0.07:
            return False
    return True


def _pushed(f: Facts, color: str, sign: int) -> Facts:
    x, y = f.blocks[color][1]  # type: ignore[misc]
    return f.with_blocks(**{color: ("table", (x, y + sign * PUSH_DISTANCE))})


def _block_tasks(color: str) -> list[Task]:
    tasks = [
        Task(
            f"lift_{color}_block",
            (f"lift the {color} block", f"pick up the {color} block", f"grasp the {color} block and raise it"),
            success=lambda s, w, c=color: w.blocks[c].held and w.blocks[c].pos[2] > s.blocks[c].pos[2] + LIFT_HEIGHT,
            precondition=lambda f, c=color: _free_table_block(f, c),
            effect=lambda f, c=color: f.with_blocks(**{c: ("held", None)}),
            color=color,
        ),
        Task(
            f"place_{color}_block_in_drawer",
            (
                f"put the {color} block in the drawer",
                f"place the {color} block into the drawer",
                f"store the {color} block in the drawer",
            ),
            success=lambda s, w, c=color: in_drawer(w, c) and not w.blocks[c].held,
            precondition=lambda f, c=color: f.drawer == "open" and (f.holding() == c or _free_table_block(f, c)),
            effect=lambda f, c=color: f.with_blocks(**{c: ("drawer", None)}),
            color=color,
        ),
    ]
    for side, sign in (("left", 1), ("right", -1)):
        tasks.append(
            Task(
                f"push_{color}_block_{side}",
                (
                    f"push the {color} block to the {side}",
                    f"slide the {color} block {side}",
                    f"nudge the {color} block {side}wards",
                ),
                success=lambda s, w, c=color, sign=sign: (
                    on_table(w, c) and (w.blocks[c].pos[1] - s.blocks[c].pos[1]) * sign >= PUSH_SUCCESS
                ),
                precondition=lambda f, c=color, sign=sign: _push_room(f, c, sign),
                effect=lambda f, c=color, sign=sign: _pushed(f, c, sign),
                color=color,
                direction=sign,
            )
        )
    return tasks


def _stack_possible(f: Facts) -> bool:
    if f.stacked():
        return False
    held = f.holding()
    others = [c for c in f.table_blocks() if c != held]
    return len(others) >= (1 if held else 2)


def _stacked(f: Facts) -> Facts:
    """Which blocks end up stacked is the agent's choice, so every block that could take part is
    marked ``stack``: later tasks may then not assume any of them is free."""
    return f.with_blocks(**{c: ("stack", None) for c, (w, _) in f.blocks.items() if w in ("table", "held")})


def _unstacked(f: Facts) -> Facts:
    return f.with_blocks(**{c: ("table", None) for c, (w, _) in f.blocks.items() if w == "stack"})


def _stack_success(start: WorldState, now: WorldState) -> bool:
    return any(not now.blocks[top].held for top, _ in stacked_pairs(now)) and held_block(now) is None


def _unstack_success(start: WorldState, now: WorldState) -> bool:
    tops = [top for top, _ in stacked_pairs(start)]
    return bool(tops) and not stacked_pairs(now) and held_block(now) is None and all(on_table(now, t) for t in tops)


def _stack_tasks() -> list[Task]:
    return [
        Task(
            "stack_blocks",
            ("stack the blocks", "put one block on top of another", "place a block on top of another block"),
            success=_stack_success,
            precondition=_stack_possible,
            effect=_stacked,
        ),
        Task(
            "unstack_blocks",
            ("unstack the blocks", "take the top block off the stack", "remove the block from the stack"),
            success=_unstack_success,
            precondition=lambda f: _hands_free(f) and f.stacked(),
            effect=_unstacked,
        ),
    ]


def _build_registry() -> dict[str, Task]:
    tasks = _drawer_tasks() + _door_tasks() + _light_tasks()
    for color in BLOCK_COLORS:
        tasks += _block_tasks(color)
    tasks += _stack_tasks()
    return {t.name: t for t in tasks}


TASKS: dict[str, Task] = _build_registry()


def get_task(name: str) -> Task:
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; `grmg tasks` lists the {len(TASKS)} tasks") from None


def feasible_tasks(facts: Facts, names: list[str] | None = None) -> list[Task]:
    pool = [get_task(n) for n in names] if names else list(TASKS.values())
    return [t for t in pool if t.precondition(facts)]


def sample_chain(
    facts: Facts, rng: np.random.Generator, length: int = 5, names: list[str] | None = None, tries: int = 200
) -> list[Task]:
    """A chain of ``length`` tasks, each feasible after the previous one's effect (CALVIN-style).
    Random restarts rather than exhaustive search: a dead end (e.g. a lifted block with the
    drawer closed and no block to stack on) just triggers another draw."""
    for _ in range(tries):
        chain: list[Task] = []
        f = facts
        while len(chain) < length:
            options = [t for t in feasible_tasks(f, names) if not chain or t.name != chain[-1].name]
            if not options:
                break
            task = options[int(rng.integers(len(options)))]
            chain.append(task)
            f = task.effect(f)
        if len(chain) == length:
            return chain
    raise RuntimeError(f"no feasible chain of {length} tasks from {facts} after {tries} tries")


def plan_to(facts: Facts, goal: Task, max_depth: int = 2) -> list[Task] | None:
    """Shortest task sequence after which ``goal`` is feasible (breadth-first over effects), e.g.
    ``[stack_blocks]`` before ``unstack_blocks``. Used to measure every task from random resets."""
    frontier: list[tuple[Facts, list[Task]]] = [(facts, [])]
    for _ in range(max_depth + 1):
        grown = []
        for f, path in frontier:
            if goal.precondition(f):
                return path
            grown += [(t.effect(f), [*path, t]) for t in feasible_tasks(f)]
        frontier = grown
    return None
