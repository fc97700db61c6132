"""The EE controller: tracking, limits, saturation and bad input, for the arm and (where the contract
is the same) the floating hand."""

import numpy as np
import pytest

from grmg.sim.arm import JOINT_RANGES
from grmg.sim.rotations import rot_z, rotation_angle
from grmg.sim.scene import WORKSPACE_HIGH, WORKSPACE_LOW

EMBODIMENTS = pytest.mark.parametrize("embodiment", ["arm", "hand"])


def _world_delta(env, dp_world, drot=(0, 0, 0), gripper=1.0):
    _, rot = env.ee_pose()
    return np.concatenate([rot.T @ np.asarray(dp_world), drot, [gripper]])


@EMBODIMENTS
def test_commanded_ee_motion_is_tracked(env_cache, embodiment):
    env = env_cache("A", embodiment=embodiment)
    env.reset(0)
    start, _ = env.ee_pose()
    for _ in range(10):
        env.step(_world_delta(env, [0.01, 0.015, -0.01]))
    end, _ = env.ee_pose()
    moved = end - start
    np.testing.assert_allclose(moved, [0.10, 0.15, -0.10], atol=0.008)
    # one step of 2 cm along the EE's own z axis (pointing down) moves the EE 2 cm down in the world
    before, _ = env.ee_pose()
    env.step([0, 0, 0.02, 0, 0, 0, 1])
    env.step([0, 0, 0, 0, 0, 0, 1])
    after, _ = env.ee_pose()
    np.testing.assert_allclose(after - before, [0, 0, -0.02], atol=0.003)


@EMBODIMENTS
def test_rotation_delta_is_in_ee_frame(env_cache, embodiment):
    env = env_cache("A", embodiment=embodiment)
    env.reset(1)
    _, r0 = env.ee_pose()
    for _ in range(3):
        env.step([0, 0, 0, 0, 0, 0.1, 1])
    env.step([0, 0, 0, 0, 0, 0, 1])
    _, r1 = env.ee_pose()
    # yaw about the EE's z axis: r1 = r0 @ Rz(0.3)
    assert rotation_angle(r1.T @ (r0 @ rot_z(0.3))) < 0.03


def test_random_actions_respect_joint_limits_and_stay_finite(env_cache):
    env = env_cache("B")
    env.reset(2)
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs = env.step(np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.3, 0.3, 3), [rng.random()]]))
        assert np.all(np.isfinite(env.data.qpos))
        for q, (lo, hi) in zip(obs.joints, JOINT_RANGES, strict=True):
            assert lo - 0.02 <= q <= hi + 0.02


@EMBODIMENTS
def test_unreachable_target_saturates_at_workspace_boundary(env_cache, embodiment):
    env = env_cache("A", embodiment=embodiment)
    env.reset(3)
    quat = env.observe(render=False).ee_quat
    for _ in range(40):
        obs = env.move_ee_to(np.array([-3.0, 0.1, 5.0]), quat, 1.0)
    # the target is clipped to the workspace box: the EE ends at its near, high boundary
    np.testing.assert_allclose(obs.ee_pos, [WORKSPACE_LOW[0], 0.1, WORKSPACE_HIGH[2]], atol=0.01)
    # a corner of the box that the arm cannot reach: IK saturates, nothing diverges (the hand reaches it)
    for _ in range(40):
        obs = env.move_ee_to(np.array([0.8, 0.48, 0.45]), quat, 1.0)
        assert np.all(np.isfinite(env.data.qpos))
    assert np.all(obs.ee_pos <= WORKSPACE_HIGH + 0.01) and np.all(obs.ee_pos >= WORKSPACE_LOW - 0.01)


@EMBODIMENTS
def test_absolute_target_is_reached(env_cache, embodiment):
    env = env_cache("C", embodiment=embodiment)
    env.reset(4)
    quat = env.observe(render=False).ee_quat
    target = np.array([0.5, 0.15, 0.2])
    for _ in range(25):
        obs = env.move_ee_to(target, quat, 0.0)
    assert np.linalg.norm(obs.ee_pos - target) < 0.005
    assert obs.gripper < 0.01  # closed on nothing


@pytest.mark.parametrize(
    "bad",
    [
        [0, 0, np.nan, 0, 0, 0, 1],
        [np.inf, 0, 0, 0, 0, 0, 1],
        [0, 0, 0, 0, 0, 0, -np.inf],
        [0, 0, 0, 0, 0, 0],
        "not an action",
    ],
)
@EMBODIMENTS
def test_bad_actions_raise_and_leave_simulator_unchanged(env_cache, bad, embodiment):
    env = env_cache("A", embodiment=embodiment)
    env.reset(5)
    before = env.get_state()
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    after = env.get_state()
    np.testing.assert_array_equal(before.qpos, after.qpos)
    np.testing.assert_array_equal(before.qvel, after.qvel)
    assert env.steps == 0


def test_bad_absolute_target_raises(env_cache):
    env = env_cache("A")
    env.reset(5)
    with pytest.raises(ValueError, match="EE target"):
        env.move_ee_to(np.array([np.nan, 0, 0.2]), np.array([1.0, 0, 0, 0]), 1.0)
