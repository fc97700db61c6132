import numpy as np

from grmg.sim.rotations import euler_to_mat, mat_to_euler, mat_to_quat, quat_to_mat, rot_x, rot_z


def test_euler_round_trip_and_convention():
    rng = np.random.default_rng(0)
    for _ in range(50):
        rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        np.testing.assert_allclose(mat_to_euler(euler_to_mat(rpy)), rpy, atol=1e-9)
    # yaw only is a rotation about z; Rz @ Ry @ Rx order
    np.testing.assert_allclose(euler_to_mat([0, 0, 0.3]), rot_z(0.3))
    np.testing.assert_allclose(euler_to_mat([0.2, 0, 0.3]), rot_z(0.3) @ rot_x(0.2))


def test_quaternion_round_trip_with_mujoco_order():
    rng = np.random.default_rng(1)
    for _ in range(50):
        r = euler_to_mat(rng.uniform(-3, 3, size=3))
        q = mat_to_quat(r)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(quat_to_mat(q), r, atol=1e-9)
    np.testing.assert_allclose(mat_to_quat(rot_z(np.pi / 2)), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
