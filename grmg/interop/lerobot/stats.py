"""Feature statistics as LeRobot stores them (``meta/stats.json`` and ``stats/...`` episode columns).

LeRobot normalises inputs and outputs of its policies with these numbers, so they must describe the
data exactly: per dimension ``min``, ``max``, ``mean``, ``std`` (population), ``count`` and the
quantiles ``q01 q10 q50 q90 q99``; for a camera, the same per colour channel over every pixel of
every frame, scaled to [0, 1] and shaped (3, 1, 1). LeRobot estimates quantiles from running
histograms; ours are exact order statistics (the inverted CDF: the smallest value whose cumulative
share reaches q), computed from the full data for vectors and from exact 256-bin pixel histograms
for cameras, which keeps a long export's memory flat.
"""

from __future__ import annotations

import numpy as np

QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}

Stats = dict[str, np.ndarray]


def vector_stats(values: np.ndarray) -> Stats:
    """Per-dimension statistics of an (N, D) array, or of an (N,) array as one dimension."""
    data = np.asarray(values, dtype=np.float64)
    data = data.reshape(len(data), -1)
    out: Stats = {
        "min": data.min(axis=0),
        "max": data.max(axis=0),
        "mean": data.mean(axis=0),
        "std": data.std(axis=0),
        "count": np.array([len(data)]),
    }
    for key, q in QUANTILES.items():
        out[key] = np.quantile(data, q, axis=0, method="inverted_cdf")
    return out


class PixelHistogram:
    """Counts of every 0..255 value per colour channel, over all frames added."""

    def __init__(self) -> None:
        self.counts = np.zeros((3, 256), dtype=np.int64)
        self.frames = 0

    def add(self, frames: np.ndarray) -> None:
        """``frames``: (N, H, W, 3) or (H, W, 3) uint8 RGB."""
        pixels = frames.reshape(-1, 3)
        for channel in range(3):
            self.counts[channel] += np.bincount(pixels[:, channel], minlength=256)
        self.frames += 1 if frames.ndim == 3 else len(frames)

    def merge(self, other: PixelHistogram) -> None:
        self.counts += other.counts
        self.frames += other.frames

    def stats(self) -> Stats:
        """The statistics in [0, 1], each (3, 1, 1); ``count`` is the number of frames, as LeRobot's."""
        values = np.arange(256, dtype=np.float64) / 255.0
        total = self.counts.sum(axis=1)
        mean = (self.counts * values).sum(axis=1) / total
        var = (self.counts * values**2).sum(axis=1) / total - mean**2
        present = self.counts > 0
        cdf = np.cumsum(self.counts, axis=1) / total[:, None]
        out: Stats = {
            "min": values[present.argmax(axis=1)],
            "max": values[255 - present[:, ::-1].argmax(axis=1)],
            "mean": mean,
            "std": np.sqrt(np.maximum(var, 0.0)),
        }
        for key, q in QUANTILES.items():
            out[key] = values[(cdf >= q - 1e-12).argmax(axis=1)]
        out = {key: value.reshape(3, 1, 1) for key, value in out.items()}
        out["count"] = np.array([self.frames])
        return out


def to_json(stats: dict[str, Stats]) -> dict[str, dict[str, list]]:
    """Nested lists for ``meta/stats.json``: integers stay integers, floats are float64."""
    return {
        feature: {key: value.tolist() for key, value in feature_stats.items()}
        for feature, feature_stats in stats.items()
    }
