"""Pushes injected into the actions an expert demonstration executes, while the expert's own actions
are what is recorded (in the spirit of DART, Laskey et al., 2017).

A policy trained on clean demonstrations only ever sees states on the expert's path; its first small
error puts it somewhere the data never showed, and the errors compound (a grasp that closes 4 cm
beside the block). Perturbing what the arm executes pushes the demonstration off that path, and the
closed-loop scripted expert (``grmg.sim.expert``) steers back from wherever it ends up: the recorded
(observation, expert action) pairs then show how to recover. The perturbation comes in short pushes
(a few steps of one random offset each) rather than as noise on every step: the expert corrects
every step, so per-step noise only jitters the arm around its path and keeps it from ever settling
within the expert's 4 mm tolerance, while a push moves it centimetres away, as a policy drifts, and
then lets it converge. Only the position deltas are perturbed, never the rotation or the gripper.
"""

from __future__ import annotations

import numpy as np

PUSH_RATE = 0.08  # chance per step that a push starts (when none is under way)
PUSH_STEPS = 3  # steps one push lasts


class ActionNoise:
    """``noise(action)``: the action to execute. During a push, one offset drawn from N(0, std^2)
    per axis (metres per step) is added to dx, dy, dz of every one of its steps."""

    def __init__(self, std: float, rng: np.random.Generator) -> None:
        if not np.isfinite(std) or std < 0:
            raise ValueError(f"action noise must be a finite std >= 0 in metres per step, got {std}")
        self.std, self.rng = std, rng
        self._offset = np.zeros(3)
        self._left = 0  # steps left in the current push

    def __call__(self, action: np.ndarray) -> np.ndarray:
        if self._left == 0 and self.rng.random() < PUSH_RATE:
            self._offset, self._left = self.rng.normal(0.0, self.std, 3), PUSH_STEPS
        executed = np.array(action, dtype=float)
        if self._left:
            executed[:3] += self._offset
            self._left -= 1
        return executed
