"""The MJCF arm matches the Panda's published modified-DH kinematics."""

import mujoco
import numpy as np

from grmg.sim.arm import JOINT_RANGES, ik_model_xml
from grmg.sim.gripper import EE_OFFSET

# Franka Emika Panda, Craig's convention: (a, d, alpha) per joint, then the flange.
PANDA_DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
]
FLANGE_D = 0.107


def _mdh(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0, a],
            [st * ca, ct * ca, -sa, -d * sa],
            [st * sa, ct * sa, ca, d * ca],
            [0, 0, 0, 1],
        ]
    )


def _dh_ee(q: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    for (a, d, alpha), theta in zip(PANDA_DH, q, strict=True):
        t = t @ _mdh(a, d, alpha, theta)
    t = t @ _mdh(0.0, FLANGE_D, 0.0, 0.0)
    return (t @ np.array([0, 0, EE_OFFSET, 1.0]))[:3]


def test_mjcf_forward_kinematics_matches_panda_dh():
    model = mujoco.MjModel.from_xml_string(ik_model_xml())
    data = mujoco.MjData(model)
    site = model.site("ee").id
    rng = np.random.default_rng(0)
    lo, hi = np.array(JOINT_RANGES).T
    for _ in range(50):
        q = rng.uniform(lo, hi)
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.site_xpos[site], _dh_ee(q), atol=1e-6)


def test_joint_limits_are_the_pandas():
    model = mujoco.MjModel.from_xml_string(ik_model_xml())
    for i, (lo, hi) in enumerate(JOINT_RANGES):
        np.testing.assert_allclose(model.jnt_range[model.joint(f"joint{i + 1}").id], [lo, hi])
    assert JOINT_RANGES[3] == (-3.0718, -0.0698)  # the elbow never straightens
