"""Teleop actions and recording without a server: the action executed is the action recorded, so an
episode's actions replayed through env.step from its start state retrace its trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from grmg.episodes import read_episode
from grmg.sim.env import MAX_DPOS, MAX_DROT, EnvConfig, TabletopEnv
from grmg.sim.rotations import euler_to_mat, mat_to_quat, quat_to_mat, rot_x, rot_z, rotation_angle
from workbench.actions import teleop_action
from workbench.config import WorkbenchConfig
from workbench.labels import Label, match_task, resolve_label, suggestions
from workbench.session import Session


def test_teleop_action_reaches_near_targets_exactly():
    rng = np.random.default_rng(0)
    for _ in range(50):
        rot = quat_to_mat(rng.normal(size=4))
        pos = rng.uniform(-0.5, 0.5, 3)
        target_rot = rot @ euler_to_mat(rng.uniform(-0.2, 0.2, 3))
        target_pos = pos + rng.uniform(-0.025, 0.025, 3)  # within reach in any frame
        a = teleop_action(pos, rot, target_pos, mat_to_quat(target_rot), 0.0)
        np.testing.assert_allclose(pos + rot @ a[:3], target_pos, atol=1e-12)
        assert rotation_angle((rot @ euler_to_mat(a[3:6])).T @ target_rot) < 1e-6  # arccos resolves ~1e-8
        assert a[6] == 0.0


def test_teleop_action_scales_far_targets_within_the_limits_along_the_line():
    rot = rot_x(np.pi)
    pos = np.array([0.4, 0.0, 0.3])
    target_pos = pos + np.array([0.3, -0.1, 0.0])
    target_rot = rot @ rot_z(1.5) @ rot_x(0.8)
    a = teleop_action(pos, rot, target_pos, mat_to_quat(target_rot), 1.0)
    assert np.max(np.abs(a[:3])) == pytest.approx(MAX_DPOS)
    assert np.max(np.abs(a[3:6])) <= MAX_DROT
    assert np.max(np.abs(a[3:6])) > 0.8 * MAX_DROT  # not needlessly slow
    step = rot @ a[:3]
    np.testing.assert_allclose(step / np.linalg.norm(step), [0.3, -0.1, 0.0] / np.linalg.norm([0.3, -0.1, 0.0]))
    assert a[6] == 1.0


def test_labels_match_task_phrasings_and_the_checkbox_wins():
    assert match_task("  Open the DRAWER. ") == "open_drawer"
    assert match_task("wave at the camera") == ""
    assert resolve_label("open the drawer", no_text=False) == Label("open the drawer", "open_drawer")
    assert resolve_label("open the drawer", no_text=True).annotation == "no_text"
    assert resolve_label("   ", no_text=False) == Label("", "")
    assert resolve_label("stack   the blocks nicely", no_text=False).instruction == "stack the blocks nicely"
    assert "open the drawer" in suggestions() and len(suggestions()) == len(set(suggestions()))


def _drive(session: Session, targets: list[tuple[np.ndarray, bool]]) -> None:
    for pos, open_ in targets:
        session.set_target(pos, session.target[1])
        session.set_gripper(open_)
        for _ in range(4):
            session.step()


def test_recorded_teleop_replays_through_env_step(tmp_path):
    session = Session(WorkbenchConfig(recordings=tmp_path, seed=7))
    home = session.target[0].copy()
    _drive(session, [(home + [0.05, 0.05, -0.05], True)])  # move away from the reset state first
    start = session.env.get_state()
    session.start_recording(Label("", ""))
    path = [
        (home + [0.10, -0.08, -0.12], True),
        (home + [0.10, -0.08, -0.12], False),
        (home + [-0.05, 0.1, 0.0], False),
    ]
    _drive(session, path)
    saved = session.save_recording(Label("open the drawer", "open_drawer"))
    assert saved is not None and saved.frames == 12
    ep = read_episode(saved.path)
    assert ep.meta.annotation == "full" and ep.meta.instruction == "open the drawer"
    assert ep.meta.task == "open_drawer" and ep.meta.success is False  # the drawer was not touched
    assert ep.meta.source == "teleop" and ep.meta.seed == 7 and ep.meta.variant == "A"
    assert list(ep.actions[:, 6]) == [1.0] * 4 + [0.0] * 8
    assert np.max(np.abs(ep.actions[:, :3])) <= MAX_DPOS

    replay = TabletopEnv(EnvConfig(variant="A", render=False))
    replay.reset(7)
    replay.set_state(start)
    states = [replay.observe().state_vector()]
    for action in ep.actions[:-1]:
        states.append(replay.step(action).state_vector())
    replay.close()
    session.close()
    err = np.abs(np.array(states) - ep.states)
    assert np.max(err[:, :3]) < 1e-4, f"EE position drifted {np.max(err[:, :3])} m"
    assert np.max(err[:, 8:]) < 1e-3, f"joints drifted {np.max(err[:, 8:])} rad"
    # The trajectory really moved (so the comparison above is not trivially true).
    assert np.sum(np.linalg.norm(np.diff(ep.states[:, :3], axis=0), axis=1)) > 0.15
    print(f"replay error: EE {np.max(err[:, :3]):.2e} m, joints {np.max(err[:, 8:]):.2e} rad")


def test_save_without_frames_leaves_no_file_and_refusals(tmp_path):
    session = Session(WorkbenchConfig(recordings=tmp_path, seed=1))
    session.start_recording(Label("", ""))
    with pytest.raises(RuntimeError, match="save or discard"):
        session.reset()
    with pytest.raises(RuntimeError, match="already recording"):
        session.start_recording(Label("", ""))
    assert session.save_recording(Label("", "")) is None
    assert list(tmp_path.iterdir()) == []
    session.start_recording(Label("", ""))
    session.step()
    session.discard_recording()
    assert list(tmp_path.iterdir()) == []
    session.close()
