"""The floating hand embodiment: no arm in the scene, the same action contract, and the unchanged
expert solving the tasks with it."""

import mujoco
import numpy as np
import pytest

from grmg.sim.arm import ARM_JOINTS, HOME_Q
from grmg.sim.demos import SetupFailed, demonstrate
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.hand import HOME_EE_POS
from grmg.sim.rotations import rot_z, rotation_angle
from grmg.sim.scene import BLOCK_COLORS, WORKSPACE_HIGH, WORKSPACE_LOW
from grmg.sim.tasks import TASKS


def _world_delta(env, dp_world, drot=(0, 0, 0), gripper=1.0):
    _, rot = env.ee_pose()
    return np.concatenate([rot.T @ np.asarray(dp_world), drot, [gripper]])


def test_hand_scene_has_no_arm_and_the_static_camera_sees_the_hand(env_cache):
    env = env_cache("A", render=True, image_size=96, embodiment="hand")
    names = {env.model.joint(i).name for i in range(env.model.njnt)}
    assert not names & set(ARM_JOINTS)
    assert {f"link{i}" for i in range(8)}.isdisjoint(env.model.body(i).name for i in range(env.model.nbody))
    env.reset(0)
    renderer = mujoco.Renderer(env.model, 96, 96)
    renderer.enable_segmentation_rendering()
    renderer.update_scene(env.data, camera="static")
    seg = renderer.render()
    renderer.close()
    seen = {int(g) for g, kind in seg.reshape(-1, 2) if kind == mujoco.mjtObj.mjOBJ_GEOM}
    hand_geoms = {env.model.geom(n).id for n in ("palm", "finger_left_pad", "finger_right_pad")}
    assert hand_geoms <= seen
    robot_geoms = {g for g in range(env.model.ngeom) if env.model.geom_contype[g] == 2}  # class robot_col
    assert robot_geoms == hand_geoms  # no other robot part anywhere in the scene


def test_hand_starts_where_the_arm_home_puts_the_ee():
    arm = TabletopEnv(EnvConfig(render=False))
    arm.data.qpos[[arm.model.jnt_qposadr[arm.model.joint(j).id] for j in ARM_JOINTS]] = HOME_Q
    mujoco.mj_forward(arm.model, arm.data)
    np.testing.assert_allclose(arm.ee_pose()[0], HOME_EE_POS, atol=2e-4)


def test_one_seed_gives_one_scene_for_both_embodiments(env_cache):
    arm, hand = env_cache("C"), env_cache("C", embodiment="hand")
    arm.reset(21)
    hand_obs = hand.reset(21)
    a, h = arm.world_state(), hand.world_state()
    for c in BLOCK_COLORS:
        np.testing.assert_allclose(a.blocks[c].pos, h.blocks[c].pos, atol=1e-3)
    assert (a.drawer, a.door, a.light_on) == pytest.approx((h.drawer, h.door, h.light_on), abs=1e-3)
    assert np.linalg.norm(hand_obs.ee_pos - HOME_EE_POS) < 0.04
    np.testing.assert_array_equal(hand_obs.joints, np.zeros(7))
    assert hand_obs.state_vector().shape == (15,)


def test_commanded_motion_and_rotation_are_tracked_in_the_ee_frame(env_cache):
    env = env_cache("A", embodiment="hand")
    env.reset(0)
    start, _ = env.ee_pose()
    for _ in range(10):
        env.step(_world_delta(env, [0.01, 0.015, -0.01]))
    np.testing.assert_allclose(env.ee_pose()[0] - start, [0.10, 0.15, -0.10], atol=0.008)
    before, _ = env.ee_pose()
    env.step([0, 0, 0.02, 0, 0, 0, 1])  # EE z points down
    env.step([0, 0, 0, 0, 0, 0, 1])
    np.testing.assert_allclose(env.ee_pose()[0] - before, [0, 0, -0.02], atol=0.003)
    _, r0 = env.ee_pose()
    for _ in range(3):
        env.step([0, 0, 0, 0, 0, 0.1, 1])
    env.step([0, 0, 0, 0, 0, 0, 1])
    assert rotation_angle(env.ee_pose()[1].T @ (r0 @ rot_z(0.3))) < 0.03


def test_absolute_targets_are_reached_and_saturate_at_the_workspace(env_cache):
    env = env_cache("B", embodiment="hand")
    env.reset(4)
    quat = env.observe(render=False).ee_quat
    target = np.array([0.5, 0.15, 0.2])
    for _ in range(25):
        obs = env.move_ee_to(target, quat, 0.0)
    assert np.linalg.norm(obs.ee_pos - target) < 0.005
    assert obs.gripper < 0.01
    for _ in range(30):
        obs = env.move_ee_to(np.array([-3.0, 0.1, 5.0]), quat, 1.0)
    np.testing.assert_allclose(obs.ee_pos, [WORKSPACE_LOW[0], 0.1, WORKSPACE_HIGH[2]], atol=0.01)
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step(np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.3, 0.3, 3), [rng.random()]]))
        assert np.all(np.isfinite(env.data.qpos))


@pytest.mark.parametrize("bad", [[0, 0, np.nan, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0]])
def test_bad_actions_raise_and_leave_the_hand_untouched(env_cache, bad):
    env = env_cache("A", embodiment="hand")
    env.reset(5)
    before = env.get_state()
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    np.testing.assert_array_equal(before.qpos, env.get_state().qpos)


@pytest.mark.parametrize(
    ("name", "variant"),
    [
        ("open_drawer", "A"),
        ("slide_door_left", "D"),
        ("turn_on_light", "B"),
        ("place_blue_block_in_drawer", "C"),
        ("unstack_blocks", "D"),
    ],
)
def test_expert_succeeds_with_the_hand(env_cache, name, variant):
    """A sample; benchmarks/expert_success.py --embodiment hand measures every task and variant."""
    env = env_cache(variant, embodiment="hand")
    results = []
    for seed in range(200, 210):
        try:
            results.append(demonstrate(env, TASKS[name], seed).success)
        except SetupFailed:
            continue
        if len(results) == 2:
            break
    assert results == [True, True]


def test_unknown_embodiment_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown embodiment 'robot'; choose one of arm, hand"):
        TabletopEnv(EnvConfig(embodiment="robot"))
