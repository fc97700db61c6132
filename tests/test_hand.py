"""The floating hand embodiment: no arm in the scene, the same action contract, and the unchanged
expert solving the tasks with it."""

import mujoco
import numpy as np
import pytest

from grmg.sim.arm import ARM_JOINTS, HOME_Q
from grmg.sim.demos import SetupFailed, demonstrate
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.hand import HOME_EE_POS, TILT_LIMIT
from grmg.sim.scene import BLOCK_COLORS, WORKSPACE_HIGH, WORKSPACE_LOW
from grmg.sim.tasks import TASKS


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


def test_random_actions_keep_the_hand_finite_and_within_its_tilt_limits(env_cache):
    """Tracking, saturation and bad input are tested for both embodiments in test_controller.py."""
    env = env_cache("B", embodiment="hand")
    env.reset(2)
    rng = np.random.default_rng(0)
    tilt = [env.model.jnt_qposadr[env.model.joint(j).id] for j in ("hand_pitch", "hand_roll")]
    for _ in range(40):
        env.step(np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.3, 0.3, 3), [rng.random()]]))
        assert np.all(np.isfinite(env.data.qpos))
        assert np.all(np.abs(env.data.qpos[tilt]) <= TILT_LIMIT + 0.02)
        pos, _ = env.ee_pose()
        assert np.all(pos >= WORKSPACE_LOW - 0.01) and np.all(pos <= WORKSPACE_HIGH + 0.01)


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
    """A sample; benchmarks/studies/expert_success.py --embodiment hand measures every task and variant."""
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
