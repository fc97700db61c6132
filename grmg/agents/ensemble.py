"""ACT-style temporal ensembling of overlapping action chunks (Zhao et al., 2023).

Without it the agent executes only the first action of each chunk and re-plans every step (GR-MG's
rule, docs/architecture.md, "Policy"). With it, every chunk predicted in the last k steps still holds an action for the
current step; those are averaged with weights ``exp(-m * i)``, ``i = 0`` for the oldest prediction,
as ACT does: older predictions weigh more, which smooths the motion without lagging behind because
the newest one is always part of the mix. The gripper is averaged too and thresholded back to the
controller's 1 (open) / 0 (closed).
"""

from __future__ import annotations

from collections import deque

import numpy as np


class TemporalEnsemble:
    def __init__(self, chunk: int, decay: float = 0.01) -> None:
        if chunk < 1:
            raise ValueError(f"chunk length must be at least 1, got {chunk}")
        if not np.isfinite(decay) or decay < 0:
            raise ValueError(f"ensemble decay m must be finite and >= 0, got {decay}")
        self.chunk, self.decay = chunk, decay
        self._chunks: deque[np.ndarray] = deque(maxlen=chunk)  # oldest first; the last was predicted now

    def reset(self) -> None:
        self._chunks.clear()

    def add(self, chunk: np.ndarray) -> np.ndarray:
        """Take this step's (k, 7) chunk and return the action to execute now."""
        chunk = np.asarray(chunk, dtype=float)
        if chunk.shape != (self.chunk, 7):
            raise ValueError(f"expected a ({self.chunk}, 7) action chunk, got shape {chunk.shape}")
        self._chunks.append(chunk)
        n = len(self._chunks)
        # The chunk predicted j steps ago (j = n-1 for the oldest) holds this step's action at row j.
        candidates = np.stack([c[n - 1 - i] for i, c in enumerate(self._chunks)])
        weights = np.exp(-self.decay * np.arange(n))
        mean = weights @ candidates / weights.sum()
        mean[6] = 1.0 if mean[6] >= 0.5 else 0.0
        return mean
