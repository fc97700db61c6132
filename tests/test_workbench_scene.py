"""The 3D view's pose maths: quaternion batches to matrices (as MuJoCo computes them) and the glide
between two control steps' poses."""

from __future__ import annotations

import mujoco
import numpy as np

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
