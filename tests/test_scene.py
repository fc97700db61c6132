"""Scene construction, cameras, variants and deterministic resets."""

import dataclasses

import numpy as np
import pytest

from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.scene import BLOCK_COLORS, LAMP_ON_RGBA
from grmg.sim.variants import HELD_OUT_VARIANT, TRAIN_VARIANTS, VARIANTS, get_variant


def test_arm_has_seven_joints_and_two_fingers(env_cache):
    env = env_cache("A")
    names = {env.model.joint(i).name for i in range(env.model.njnt)}
    assert {f"joint{i}" for i in range(1, 8)} <= names
    assert {"finger_left", "finger_right", "drawer", "door", "button"} <= names
    assert {f"block_{c}" for c in BLOCK_COLORS} <= names
    assert env.n_substeps == 50  # 10 Hz control over 2 ms physics


def test_reset_is_deterministic_per_seed(env_cache):
    env = env_cache("A")
    env.reset(11)
    a = env.get_state()
    env.step([0.01, 0, 0, 0, 0, 0, 1])
    env.reset(11)
    b = env.get_state()
    np.testing.assert_array_equal(a.qpos, b.qpos)
    assert a.light_on == b.light_on
    env.reset(12)
    assert not np.array_equal(env.get_state().qpos, a.qpos)
    # a fresh environment gives the same start too, and the same after identical actions
    other = TabletopEnv(EnvConfig(variant="A", render=False))
    other.reset(11)
    np.testing.assert_array_equal(other.get_state().qpos, a.qpos)
    env.reset(11)
    for _ in range(3):
        env.step([0.01, 0.0, 0.0, 0, 0, 0.05, 0])
        other.step([0.01, 0.0, 0.0, 0, 0, 0.05, 0])
    np.testing.assert_array_equal(env.get_state().qpos, other.get_state().qpos)


def test_state_save_and_restore(env_cache):
    env = env_cache("B")
    env.reset(3)
    saved = env.get_state()
    for _ in range(3):
        env.step([0.02, 0.0, 0.01, 0, 0, 0, 0])
    moved = env.get_state()
    env.set_state(saved)
    np.testing.assert_array_equal(env.get_state().qpos, saved.qpos)
    for _ in range(3):
        env.step([0.02, 0.0, 0.01, 0, 0, 0, 0])
    np.testing.assert_allclose(env.get_state().qpos, moved.qpos, atol=1e-12)


def test_blocks_start_in_the_variant_region(env_cache):
    for v in VARIANTS:
        env = env_cache(v)
        (x0, x1), (y0, y1) = get_variant(v).block_region
        for seed in range(5):
            env.reset(seed)
            ws = env.world_state()
            xy = np.array([ws.blocks[c].pos[:2] for c in BLOCK_COLORS])
            assert np.all((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1))
            dists = [np.linalg.norm(xy[i] - xy[j]) for i in range(3) for j in range(i + 1, 3)]
            assert min(dists) > 0.07


@pytest.mark.parametrize("size", [64, 128, 224])
def test_cameras_render_at_the_configured_size(env_cache, size):
    env = env_cache("A", render=True, image_size=size)
    obs = env.reset(0)
    assert set(obs.images) == {"static", "wrist"}
    for img in obs.images.values():
        assert img.shape == (size, size, 3) and img.dtype == np.uint8
        assert img.std() > 10  # a real picture, not a blank buffer
    assert obs.state_vector().shape == (15,)


def test_variants_differ_visibly_and_in_layout(env_cache):
    images = {}
    for v in VARIANTS:
        env = env_cache(v, render=True)
        images[v] = env.reset(0).images["static"]
    names = list(VARIANTS)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            diff = np.abs(images[a].astype(int) - images[b].astype(int)).mean()
            assert diff > 8, f"variants {a} and {b} look alike (mean abs diff {diff:.1f})"
            va, vb = get_variant(a), get_variant(b)
            assert (va.drawer_xy, va.door_xy, va.button_xy, va.block_region) != (
                vb.drawer_xy,
                vb.door_xy,
                vb.button_xy,
                vb.block_region,
            )
    assert HELD_OUT_VARIANT not in TRAIN_VARIANTS


def test_unknown_variant_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown scene variant 'E'"):
        get_variant("E")


def test_button_press_toggles_the_lamp_visibly(env_cache):
    env = env_cache("A", render=True)
    for seed in range(20):
        env.reset(seed)
        if not env.light_on:
            break
    off = env.render()["static"]
    lamp = env.model.geom("lamp_bulb").id
    env.set_state(dataclasses.replace(env.get_state(), light_on=True))
    on = env.render()["static"]
    np.testing.assert_allclose(env.model.geom_rgba[lamp], LAMP_ON_RGBA)
    assert np.abs(on.astype(int) - off.astype(int)).sum() > 500
