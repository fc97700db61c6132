"""The workbench's Run policy panel: a real viser server and MuJoCo scene, tiny GR-MG checkpoints
trained in the test, a scripted tab that clicks and drags. The agent drives the live arm, its goal
image and progress reach the tab, and Take over hands the gizmo the arm and records the correction."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _tiny_agent import TinyModels, train_tiny
from test_workbench_app import _drag_to, _episodes, _notes
from workbench_helpers import controlling_tab, running_workbench, wait_for
from wsclient import ScriptedTab

from grmg.episodes import read_episode
from grmg.sim.tasks import TASKS, Task, facts_from_world, feasible_tasks


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> TinyModels:
    return train_tiny(tmp_path_factory.mktemp("tiny-workbench"))


@pytest.fixture
def bench(tmp_path, models):
    with running_workbench(tmp_path / "recordings", policy=str(models.policy), goalgen=str(models.goalgen)) as wb:
        yield wb


@pytest.fixture
def tab(bench):
    with controlling_tab(bench) as t:
        yield t


def _feasible_block_task(bench) -> Task:
    """A block task this scene allows (a tiny untrained agent will not finish it in a few steps)."""
    return next(t for t in feasible_tasks(facts_from_world(bench.session.env.world_state())) if t.color)


def _run(tab: ScriptedTab, bench, phrase: str, steps: int) -> None:
    panel = bench.policy
    tab.set_value(panel.field.suggest, phrase)
    wait_for(lambda: panel.field.text.value == phrase, "the suggestion to fill the instruction")
    tab.click(panel.run)
    wait_for(lambda: panel.agent is not None and panel.agent.state.step >= steps, f"{steps} agent steps", 60)


def test_the_agent_drives_then_take_over_records_the_correction(bench, tab):
    panel, session = bench.policy, bench.session
    start = session.obs.ee_pos.copy()
    task = _feasible_block_task(bench)
    phrase = task.instructions[0]
    _run(tab, bench, phrase, steps=8)
    assert session.driver is not None and not bench.teleop.gizmo.visible
    agent = panel.agent
    assert agent.state.instruction == phrase and agent.state.generations >= 2  # n = N - 1 = 6: steps 0 and 6
    assert np.linalg.norm(session.obs.ee_pos - start) > 1e-3  # the arm moved under the agent's actions
    # The tab is shown the goal image the agent generated and its predicted progress.
    wait_for(lambda: tab.gui_value(panel.goal, "_data") is not None, "the goal image")
    shown = cv2.imdecode(np.frombuffer(tab.gui_value(panel.goal, "_data"), np.uint8), cv2.IMREAD_COLOR)
    assert shown.shape[:2] == agent.state.goal.shape[:2]
    wait_for(lambda: isinstance(tab.gui_value(panel.progress, "value"), float), "the progress bar")
    assert "goal images" in panel.info.content
    # Recording is refused while the policy drives (its actions are not the operator's).
    tab.click(bench.record.record)
    wait_for(lambda: any("Take over" in str(n) for n in _notes(tab)), "the refusal")
    assert not session.recorder.active

    tab.click(panel.take_over)
    wait_for(lambda: session.recorder.active, "the correction to start recording")
    handed = session.obs.ee_pos.copy()
    assert session.driver is None and panel.agent is None and bench.teleop.gizmo.visible
    assert np.linalg.norm(session.target[0] - handed) < 0.02  # the gizmo starts where the arm is
    assert bench.record.instruction.value == phrase
    target = _drag_to(tab, bench, np.array([0.0, 0.06, 0.04]))
    wait_for(lambda: session.recorder.frames >= 12, "12 recorded frames")
    tab.click(bench.record.save)
    wait_for(lambda: _episodes(bench), "the saved correction")
    ep = read_episode(_episodes(bench)[0])
    assert ep.meta.source == "teleop" and ep.meta.instruction == phrase and ep.meta.task == task.name
    assert np.linalg.norm(ep.states[0, :3] - handed) < 0.02  # it starts where the agent left the arm
    assert np.linalg.norm(ep.states[-1, :3] - target) < 0.01  # and follows the operator's gizmo


def test_stop_an_infeasible_task_and_a_bad_checkpoint(bench, tab, tmp_path):
    panel = bench.policy
    done = next(t for t in TASKS.values() if not t.precondition(facts_from_world(bench.session.env.world_state())))
    tab.set_value(panel.field.text, done.instructions[0])
    wait_for(lambda: panel.field.text.value == done.instructions[0], "the instruction")
    tab.click(panel.run)
    wait_for(lambda: any("not feasible in this scene" in str(n) for n in _notes(tab)), "the infeasible task refused")
    assert panel.agent is None and bench.session.driver is None
    free = "wiggle a little"  # free text: no task, runs until Max steps or Stop
    tab.set_value(panel.field.text, free)
    wait_for(lambda: panel.field.text.value == free, "the free-form instruction")
    tab.set_value(panel.policy_path, str(tmp_path / "nothing-here"))
    wait_for(lambda: panel.policy_path.value.endswith("nothing-here"), "the typed path")
    tab.click(panel.run)
    wait_for(lambda: any("nothing-here" in str(n) for n in _notes(tab)), "the bad checkpoint reported")
    assert panel.agent is None and bench.session.driver is None
    tab.set_value(panel.policy_path, bench.config.policy)
    wait_for(lambda: panel.policy_path.value == bench.config.policy, "the good path")
    tab.set_value(panel.max_steps, 5)
    wait_for(lambda: panel.max_steps.value == 5, "max steps")
    tab.click(panel.run)
    wait_for(lambda: "reached Max steps after 5 steps" in bench.status.text, "the agent to stop at Max steps", 60)
    assert bench.session.driver is None and panel.run.disabled is False
    # The outcome is shown in the Run policy panel itself, not only in the status line at the top.
    outcome = "**Last run:** reached Max steps after 5 steps."
    wait_for(lambda: tab.gui_value(panel.info, "_markdown") == outcome, "the outcome in the panel")
    tab.set_value(panel.max_steps, 500)
    wait_for(lambda: panel.max_steps.value == 500, "max steps")
    tab.click(panel.run)
    wait_for(lambda: panel.agent is not None and panel.agent.state.step >= 2, "the agent to run again")
    tab.click(panel.stop)
    wait_for(lambda: "Policy stopped" in bench.status.text, "the stop")
    assert bench.session.driver is None and not bench.session.recorder.active
    assert panel.info.content.startswith("**Last run:** stopped after ")


def test_a_fresh_workbench_runs_the_shipped_checkpoints(tmp_path):
    """No checkpoint given: the panel is filled with the shipped `default` models and they drive the arm."""
    with running_workbench(tmp_path / "recordings") as bench, controlling_tab(bench) as tab:
        panel = bench.policy
        assert (panel.policy_path.value, panel.goalgen_path.value) == ("default", "default")
        start = bench.session.obs.ee_pos.copy()
        _run(tab, bench, _feasible_block_task(bench).instructions[0], steps=3)
        assert panel.agent.state.generations >= 1 and panel.agent.state.goal is not None
        assert np.linalg.norm(bench.session.obs.ee_pos - start) > 1e-3
        tab.click(panel.stop)
        wait_for(lambda: panel.agent is None, "the agent to stop")
