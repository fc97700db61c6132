"""Goal image quality as the paper's Table II reports it: MSE on the 0-255 scale, PSNR and SSIM.

SSIM is Wang et al. (2004) with the usual constants (11x11 Gaussian window, sigma 1.5, K1 0.01,
K2 0.03, L 255), computed per RGB channel and averaged: scikit-image's ``structural_similarity(...,
channel_axis=-1, gaussian_weights=True, use_sample_covariance=False, data_range=255)``, which it
matched to 1e-12 on noisy and blurred 64 and 128 px images when written. NumPy and OpenCV only, so
evaluation needs no extra dependency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

_C1, _C2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2


def _check(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if a.shape != b.shape or a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"images must both be (H, W, 3); got {a.shape} and {b.shape}")
    return a.astype(np.float64), b.astype(np.float64)


def mse(a: np.ndarray, b: np.ndarray) -> float:
    x, y = _check(a, b)
    return float(np.mean((x - y) ** 2))


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """In dB; infinite for identical images."""
    err = mse(a, b)
    return math.inf if err == 0 else 10 * math.log10(255.0**2 / err)


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    x, y = _check(a, b)

    def blur(img: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(img, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    mx, my = blur(x), blur(y)
    vx, vy, cxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
    s = ((2 * mx * my + _C1) * (2 * cxy + _C2)) / ((mx * mx + my * my + _C1) * (vx + vy + _C2))
    pad = 5  # drop the border where the window is not fully inside, as scikit-image does
    return float(s[pad:-pad, pad:-pad].mean()) if min(x.shape[:2]) > 2 * pad else float(s.mean())


@dataclass(frozen=True)
class GoalImageScores:
    n: int
    mse: float
    psnr: float  # mean of per-image PSNR (identical pairs capped at 100 dB so one cannot dominate)
    ssim: float

    def to_json(self) -> dict:
        return {"n": self.n, "mse": self.mse, "psnr": self.psnr, "ssim": self.ssim}


def score(generated: np.ndarray, truth: np.ndarray) -> GoalImageScores:
    """Mean scores over a batch of (B, H, W, 3) uint8 pairs."""
    if len(generated) != len(truth) or len(generated) == 0:
        raise ValueError(f"need as many generated as true images, at least one; got {len(generated)}, {len(truth)}")
    pairs = list(zip(generated, truth, strict=True))
    return GoalImageScores(
        n=len(pairs),
        mse=float(np.mean([mse(g, t) for g, t in pairs])),
        psnr=float(np.mean([min(psnr(g, t), 100.0) for g, t in pairs])),
        ssim=float(np.mean([ssim(g, t) for g, t in pairs])),
    )
