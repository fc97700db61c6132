"""End-effector controller: EE pose targets -> joint position targets through mink IK.

Teleop (absolute targets), the scripted expert and the learned policy (7-D delta actions) all go
through :meth:`EEController.solve`, so every source of actions moves the arm the same way. IK runs
on an arm-only model: the objects never enter the QP, which keeps each solve sub-millisecond.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from grmg.sim.arm import ARM_JOINTS, HOME_Q, JOINT_VEL_LIMITS, ik_model_xml
from grmg.sim.gripper import EE_SITE


@dataclass(frozen=True)
class ControllerConfig:
    position_cost: float = 1.0
    orientation_cost: float = 0.5
    posture_cost: float = 5e-3
    damping: float = 1e-3
    iterations: int = 3  # QP solves per control step; each integrates a third of the step
    solver: str = "daqp"


class EEController:
    """mink IK: a FrameTask on the EE site plus a PostureTask towards the home posture, under
    joint-position and joint-velocity limits, so targets out of reach saturate instead of
    producing wild joint motions or NaNs."""

    def __init__(self, control_dt: float, config: ControllerConfig = ControllerConfig()) -> None:
        self.config = config
        self.control_dt = control_dt
        self.model = mujoco.MjModel.from_xml_string(ik_model_xml())
        self.configuration = mink.Configuration(self.model)
        self.ee_task = mink.FrameTask(
            EE_SITE, "site", position_cost=config.position_cost, orientation_cost=config.orientation_cost
        )
        self.posture_task = mink.PostureTask(self.model, cost=config.posture_cost)
        q_home = np.zeros(self.model.nq)
        q_home[: len(ARM_JOINTS)] = HOME_Q
        self.posture_task.set_target(q_home)
        velocities = dict(zip(ARM_JOINTS, JOINT_VEL_LIMITS, strict=True))
        self.limits = [mink.ConfigurationLimit(self.model), mink.VelocityLimit(self.model, velocities)]

    def solve(self, q_arm: np.ndarray, target_pos: np.ndarray, target_rot: np.ndarray) -> np.ndarray:
        """Joint targets that move the EE from configuration ``q_arm`` towards the target pose
        within one control step (joint velocity limits bound how far)."""
        q = np.zeros(self.model.nq)
        q[: len(ARM_JOINTS)] = q_arm
        self.configuration.update(q)
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target_rot), target_pos)
        self.ee_task.set_target(target)
        dt = self.control_dt / self.config.iterations
        for _ in range(self.config.iterations):
            velocity = mink.solve_ik(
                self.configuration,
                [self.ee_task, self.posture_task],
                dt,
                self.config.solver,
                damping=self.config.damping,
                limits=self.limits,
            )
            self.configuration.integrate_inplace(velocity, dt)
        return self.configuration.q[: len(ARM_JOINTS)].copy()
