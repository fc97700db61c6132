"""Embodiments: what carries the hand, and how an EE pose target becomes servo targets.

``TabletopEnv`` owns the scene, the action contract, the gripper and everything it observes; an
embodiment only contributes its bodies and actuators to the MJCF, its start pose, and the step from
an EE target to the ``ctrl`` of its own joint servos. Both embodiments carry the same hand, so the
expert's scripts, the tasks and the cameras work unchanged on either.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import mujoco
import numpy as np

from grmg.sim.arm import ARM_JOINTS, HOME_Q, arm_actuators_xml, arm_body_xml
from grmg.sim.controller import ControllerConfig, EEController
from grmg.sim.hand import HAND_JOINTS, HOME_EE_POS, floating_hand_actuators_xml, floating_hand_xml, joint_targets


class Embodiment(ABC):
    """One robot body bound to a compiled scene model."""

    name: str
    joint_names: tuple[str, ...]
    # MJCF builders: the robot's <body> tree for the worldbody, and its <actuator> section (joint
    # servos, then the gripper servo); static, because the scene XML is needed before any model exists
    body_xml: Callable[[], str]
    actuators_xml: Callable[[], str]

    def __init__(self, model: mujoco.MjModel, control_dt: float, controller: ControllerConfig) -> None:
        self._qpos = np.array([model.jnt_qposadr[model.joint(j).id] for j in self.joint_names])
        self._ctrl = np.array([model.actuator(f"act_{j}").id for j in self.joint_names])

    def set_joints(self, data: mujoco.MjData, q: np.ndarray) -> None:
        """Put the joints at ``q`` and hold them there."""
        data.qpos[self._qpos] = q
        data.ctrl[self._ctrl] = q

    @abstractmethod
    def reset(self, data: mujoco.MjData, noise: np.ndarray) -> None:
        """Start pose near home; ``noise`` is 7 draws from U(-0.05, 0.05) of the reset's RNG, the
        same draws for every embodiment so that one seed gives one scene."""

    @abstractmethod
    def command(self, data: mujoco.MjData, target_pos: np.ndarray, target_rot: np.ndarray) -> None:
        """Set the joint servos' targets for one control step towards the EE pose target."""

    @abstractmethod
    def joints(self, data: mujoco.MjData) -> np.ndarray:
        """The 7 numbers reported as ``Observation.joints``."""


class ArmEmbodiment(Embodiment):
    """The Franka-like arm, driven through mink IK (grmg/sim/controller.py)."""

    name = "arm"
    joint_names = ARM_JOINTS
    body_xml = staticmethod(arm_body_xml)
    actuators_xml = staticmethod(arm_actuators_xml)

    def __init__(self, model: mujoco.MjModel, control_dt: float, controller: ControllerConfig) -> None:
        super().__init__(model, control_dt, controller)
        self.controller = EEController(control_dt, controller)

    def reset(self, data: mujoco.MjData, noise: np.ndarray) -> None:
        self.set_joints(data, HOME_Q + noise)

    def command(self, data: mujoco.MjData, target_pos: np.ndarray, target_rot: np.ndarray) -> None:
        data.ctrl[self._ctrl] = self.controller.solve(data.qpos[self._qpos], target_pos, target_rot)

    def joints(self, data: mujoco.MjData) -> np.ndarray:
        return data.qpos[self._qpos].copy()


class HandEmbodiment(Embodiment):
    """The floating hand (grmg/sim/hand.py): no arm, so ``joints`` reports zeros(7). Its mount joints
    are the EE pose itself, already in ``ee_pos``/``ee_quat``; repeating them under the arm's name
    would make a policy read hand data as arm postures."""

    name = "hand"
    joint_names = HAND_JOINTS
    body_xml = staticmethod(floating_hand_xml)
    actuators_xml = staticmethod(floating_hand_actuators_xml)

    def reset(self, data: mujoco.MjData, noise: np.ndarray) -> None:
        # +-2 cm around the arm's home EE position, +-0.05 rad in yaw, pitch and roll
        self.set_joints(data, np.array([*(HOME_EE_POS + 0.4 * noise[:3]), noise[5], noise[4], noise[3]]))

    def command(self, data: mujoco.MjData, target_pos: np.ndarray, target_rot: np.ndarray) -> None:
        data.ctrl[self._ctrl] = joint_targets(data.qpos[self._qpos], target_pos, target_rot)

    def joints(self, data: mujoco.MjData) -> np.ndarray:
        return np.zeros(7)


EMBODIMENTS: dict[str, type[Embodiment]] = {"arm": ArmEmbodiment, "hand": HandEmbodiment}


def embodiment_class(name: str) -> type[Embodiment]:
    try:
        return EMBODIMENTS[name]
    except KeyError:
        raise ValueError(f"unknown embodiment {name!r}; choose one of {', '.join(EMBODIMENTS)}") from None
