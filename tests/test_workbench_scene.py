"""The 3D view: its pose maths (quaternion batches to matrices as MuJoCo computes them, the glide
between two control steps' poses) and its colours, read from the scene nodes a tab is sent: the
variant's table and the lamp's state, as the cameras show them."""

from __future__ import annotations

import io

import mujoco
import numpy as np
import trimesh
from workbench_helpers import controlling_tab, running_workbench, wait_for
from wsclient import ScriptedTab

from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.scene import LAMP_OFF_RGBA, LAMP_ON_RGBA
from grmg.sim.variants import get_variant
from workbench.scene_view import interpolate, quats_to_mats


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quats_to_mats_matches_mujoco():
    q = _unit(np.random.default_rng(0), 20)
    mats = quats_to_mats(q)
    for quat, mat in zip(q, mats, strict=True):
        expected = np.zeros(9)
        mujoco.mju_quat2Mat(expected, quat)
        np.testing.assert_allclose(mat, expected.reshape(3, 3), atol=1e-12)


def test_interpolate_ends_on_both_poses_and_takes_the_short_way():
    rng = np.random.default_rng(1)
    a = (rng.normal(size=(5, 3)), _unit(rng, 5))
    b = (rng.normal(size=(5, 3)), _unit(rng, 5))
    np.testing.assert_allclose(interpolate(a, b, 0.0)[0], a[0])
    np.testing.assert_allclose(interpolate(a, b, 1.0)[0], b[0])
    ends = interpolate(a, b, 1.0)[1]
    np.testing.assert_allclose(np.abs(np.sum(ends * b[1], axis=1)), 1.0)  # b up to sign
    pos, quat = interpolate(a, b, 0.5)
    np.testing.assert_allclose(pos, (a[0] + b[0]) / 2)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0)
    # -q is the same rotation as q: gliding from q to -q must not swing through another orientation.
    same = interpolate((a[0], a[1]), (a[0], -a[1]), 0.5)[1]
    np.testing.assert_allclose(np.abs(np.sum(same * a[1], axis=1)), 1.0)


def _node_colors(tab: ScriptedTab, name: str) -> set[tuple[int, ...]]:
    """The vertex colours (RGBA, 0-255) of the latest mesh a tab was sent for a scene node."""
    glbs = [m for m in list(tab.messages) if m["type"] == "GlbMessage" and m["name"] == name]
    if not glbs:
        return set()
    scene = trimesh.load(io.BytesIO(glbs[-1]["props"]["glb_data"]), file_type="glb")
    return {tuple(int(c) for c in rgba) for g in scene.geometry.values() for rgba in g.visual.vertex_colors}


def _near(colors: set[tuple[int, ...]], rgb: np.ndarray) -> bool:
    return any(np.abs(np.array(c[:3]) - 255 * rgb).max() <= 2 for c in colors)


def _lamp_seeds() -> tuple[int, int]:
    """A seed whose scene starts with the lamp off and one with it on."""
    env = TabletopEnv(EnvConfig(render=False))
    states = {}
    for seed in range(50):
        env.reset(seed)
        states.setdefault(env.light_on, seed)
    env.close()
    return states[False], states[True]


def test_the_3d_view_shows_the_variants_table_and_the_lamps_state(tmp_path):
    off, on = _lamp_seeds()
    table, lamp = "/fixed_bodies/world/group0", "/fixed_bodies/lamp/group0"
    a, d = get_variant("A"), get_variant("D")
    with running_workbench(tmp_path, seed=off) as bench, controlling_tab(bench) as tab:

        def lamp_is(lit: bool) -> bool:
            shown, hidden = (LAMP_ON_RGBA, LAMP_OFF_RGBA) if lit else (LAMP_OFF_RGBA, LAMP_ON_RGBA)
            colors = _node_colors(tab, lamp)
            return _near(colors, shown[:3]) and not _near(colors, hidden[:3])

        wait_for(lambda: _node_colors(tab, table) and _node_colors(tab, lamp), "the scene nodes")
        assert not bench.session.env.light_on and lamp_is(False)
        assert _near(_node_colors(tab, table), np.array(a.table_rgb1))  # A: flat wood, not white
        assert (255, 255, 255, 255) not in _node_colors(tab, table)

        bench.session.reset(on)
        assert bench.session.env.light_on
        wait_for(lambda: lamp_is(True), "the lamp to light up in the view")

        tab.set_value(bench.teleop.variant, "D")
        checker = (np.array(d.table_rgb1) + np.array(d.table_rgb2)) / 2  # D: green checker, half of each
        wait_for(lambda: _near(_node_colors(tab, table), checker), "variant D's table in the view")
        wait_for(lambda: lamp_is(bench.session.env.light_on), "variant D's lamp in the view")
