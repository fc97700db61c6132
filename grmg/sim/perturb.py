"""Noise injected into the actions an expert demonstration executes, while the expert's own actions
are what is recorded (DART, Laskey et al., 2017).

A policy trained on clean demonstrations only ever sees states on the expert's path; its first small
error puts it somewhere the data never showed, and the errors compound (a grasp that closes 4 cm
beside the block). Perturbing what the arm executes pushes the demonstration off that path, and the
closed-loop scripted expert (``grmg.sim.expert``) steers back from wherever it ends up: the recorded
(observation, expert action) pairs then show how to recover. The noise is temporally correlated
(first-order autoregressive) so that the arm drifts by centimetres, as a policy does, rather than
jittering around the path; only the position deltas are perturbed, never the gripper.
"""

from __future__ import annotations

import numpy as np

CORRELATION = 0.7  # step-to-step correlation of the noise


class ActionNoise:
    """``noise(action)``: the action to execute, ``action`` with correlated Gaussian noise of
    stationary standard deviation ``std`` metres per step added to dx, dy, dz."""

    def __init__(self, std: float, rng: np.random.Generator, correlation: float = CORRELATION) -> None:
        if not np.isfinite(std) or std < 0:
            raise ValueError(f"action noise must be a finite std >= 0 in metres per step, got {std}")
        if not 0 <= correlation < 1:
            raise ValueError(f"noise correlation must be in [0, 1), got {correlation}")
        self.std, self.rng, self.correlation = std, rng, correlation
        self._state = np.zeros(3)

    def __call__(self, action: np.ndarray) -> np.ndarray:
        innovation = self.std * np.sqrt(1 - self.correlation**2)
        self._state = self.correlation * self._state + self.rng.normal(0.0, innovation, 3)
        executed = np.array(action, dtype=float)
        executed[:3] += self._state
        return executed
