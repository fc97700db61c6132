"""Task registry: phrasings, success predicates on hand-made states, preconditions, chains."""

import dataclasses
import itertools

import numpy as np
import pytest
from conftest import world

from grmg.sim.scene import DRAWER_FLOOR, DRAWER_TRAVEL
from grmg.sim.tasks import TASKS, facts_from_world, feasible_tasks, get_task, plan_to, sample_chain
from grmg.sim.variants import get_variant
from grmg.sim.world import BlockState, drawer_slots


def _moved(ws, color, pos, held=False):
    ws = dataclasses.replace(ws, blocks=dict(ws.blocks))
    ws.blocks[color] = BlockState(np.array(pos, dtype=float), held=held)
    return ws


def test_registry_has_enough_distinct_tasks_with_three_phrasings():
    assert len(TASKS) >= 14
    phrasings = [p for t in TASKS.values() for p in t.instructions]
    assert len(phrasings) == len(set(phrasings)), "an instruction is shared by two tasks"
    for t in TASKS.values():
        assert len(t.instructions) >= 3 and all(p.strip() == p and p for p in t.instructions)
    with pytest.raises(ValueError, match="unknown task 'fly'"):
        get_task("fly")


def test_drawer_door_and_light_predicates():
    closed, opened = world(drawer=0.0), world(drawer=-DRAWER_TRAVEL)
    assert TASKS["open_drawer"].success(closed, opened) and not TASKS["open_drawer"].success(closed, closed)
    assert TASKS["open_drawer"].success(closed, world(drawer=-0.11))
    assert not TASKS["open_drawer"].success(closed, world(drawer=-0.05))  # half open is not open
    assert TASKS["close_drawer"].success(opened, closed) and not TASKS["close_drawer"].success(
        opened, world(drawer=-0.05)
    )
    left, right = world(door=0.09), world(door=-0.09)
    assert TASKS["slide_door_left"].success(right, left) and not TASKS["slide_door_left"].success(
        right, world(door=0.0)
    )
    assert TASKS["slide_door_right"].success(left, right) and not TASKS["slide_door_right"].success(left, left)
    off, on = world(light_on=False), world(light_on=True)
    assert TASKS["turn_on_light"].success(off, on) and not TASKS["turn_on_light"].success(off, off)
    assert TASKS["turn_off_light"].success(on, off) and not TASKS["turn_off_light"].success(on, on)


def test_lift_needs_height_and_a_grasp():
    start = world()
    lift = TASKS["lift_red_block"]
    assert lift.success(start, _moved(start, "red", [0.45, -0.08, 0.09], held=True))
    assert not lift.success(start, _moved(start, "red", [0.45, -0.08, 0.09], held=False))  # thrown, not held
    assert not lift.success(start, _moved(start, "red", [0.45, -0.08, 0.05], held=True))  # not high enough
    assert not lift.success(start, _moved(start, "green", [0.45, 0.0, 0.09], held=True))  # wrong block


def test_push_needs_displacement_in_the_right_direction_on_the_table():
    start = world()
    left, right = TASKS["push_green_block_left"], TASKS["push_green_block_right"]
    assert left.success(start, _moved(start, "green", [0.46, 0.09, 0.02]))
    assert not left.success(start, _moved(start, "green", [0.46, 0.05, 0.02]))  # too short
    assert not left.success(start, _moved(start, "green", [0.46, -0.09, 0.02]))  # wrong way
    assert right.success(start, _moved(start, "green", [0.46, -0.09, 0.02]))
    assert not left.success(start, _moved(start, "green", [0.46, 0.09, 0.07], held=True))  # carried, not pushed


def test_place_in_drawer_follows_the_drawer():
    start = world(drawer=-DRAWER_TRAVEL)
    slots = drawer_slots(start)
    assert all(p[2] == pytest.approx(DRAWER_FLOOR + 0.02) for p in slots)
    assert min(np.linalg.norm(a - b) for i, a in enumerate(slots) for b in slots[i + 1 :]) > 0.049
    place = TASKS["place_blue_block_in_drawer"]
    assert all(place.success(start, _moved(start, "blue", p)) for p in slots)
    inside = slots[0]
    assert place.success(start, _moved(start, "blue", inside))
    assert not place.success(start, _moved(start, "blue", inside, held=True))  # still in the hand
    fx, fy = get_variant("A").drawer_xy
    assert not place.success(start, _moved(start, "blue", [fx - 0.2, fy, 0.02]))  # in front of the drawer
    # the same point is outside the interior once the drawer is closed again
    assert not place.success(start, dataclasses.replace(_moved(start, "blue", inside), drawer=0.0))


def test_stack_and_unstack():
    start = world()
    stacked = _moved(start, "red", [0.452, 0.002, 0.061])
    assert TASKS["stack_blocks"].success(start, stacked)
    assert not TASKS["stack_blocks"].success(start, _moved(start, "red", [0.452, 0.002, 0.061], held=True))
    assert not TASKS["stack_blocks"].success(start, _moved(start, "red", [0.50, 0.0, 0.061]))  # beside, in the air
    unstack = TASKS["unstack_blocks"]
    assert unstack.success(stacked, _moved(stacked, "red", [0.40, 0.05, 0.02]))
    assert not unstack.success(stacked, stacked)
    assert not unstack.success(start, start)  # nothing was stacked


def test_facts_and_preconditions_follow_the_state():
    facts = facts_from_world(world())
    names = {t.name for t in feasible_tasks(facts)}
    assert {"open_drawer", "slide_door_left", "turn_on_light", "lift_red_block", "stack_blocks"} <= names
    assert not {"close_drawer", "slide_door_right", "turn_off_light", "unstack_blocks"} & names
    assert not any(n.startswith("place_") for n in names)  # drawer closed
    # with the middle block between them, red cannot be pushed left far, and green has room
    assert "push_red_block_left" not in names
    held = facts_from_world(_moved(world(drawer=-DRAWER_TRAVEL), "red", [0.45, -0.08, 0.1], held=True))
    held_names = {t.name for t in feasible_tasks(held)}
    assert held_names == {"place_red_block_in_drawer", "stack_blocks"}


def test_sampled_chains_respect_preconditions():
    rng = np.random.default_rng(0)
    for seed in range(200):
        ws = world(
            drawer=[0.0, -DRAWER_TRAVEL][seed % 2], light_on=bool(seed % 3 == 0), door=[-0.09, 0.09][seed % 5 % 2]
        )
        facts = facts_from_world(ws)
        chain = sample_chain(facts, rng, 5)
        assert len(chain) == 5
        for task in chain:
            assert task.precondition(facts), f"{task.name} infeasible in chain {[t.name for t in chain]}"
            facts = task.effect(facts)
        assert all(a.name != b.name for a, b in itertools.pairwise(chain))


def test_plan_to_finds_setup_tasks():
    facts = facts_from_world(world())
    assert [t.name for t in plan_to(facts, TASKS["unstack_blocks"])] == ["stack_blocks"]
    assert [t.name for t in plan_to(facts, TASKS["place_red_block_in_drawer"])] == ["open_drawer"]
    assert plan_to(facts, TASKS["open_drawer"]) == []
