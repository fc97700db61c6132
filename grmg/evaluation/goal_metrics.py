"""Goal image quality as the paper's Table II reports it (MSE on the 0-255 scale, PSNR, SSIM), on the
full frame and on the region that changes.

Most of a frame 0.7 s ahead is the same static scene, so full-frame scores mostly reward copying the
current frame; the changed region (where the arm and the objects go) is where a goal image carries
information, and it is scored separately with the same metrics.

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
CHANGE_THRESHOLD = 25  # of 255: below it a pixel is rendering noise or shading, not motion
CHANGE_DILATION = 5  # side of the square the changed pixels are dilated by


def _check(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if a.shape != b.shape or a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"images must both be (H, W, 3); got {a.shape} and {b.shape}")
    return a.astype(np.float64), b.astype(np.float64)


def changed_region(current: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Where the scene changes between the current frame and the true goal, as an (H, W) bool mask:
    pixels where any channel differs by more than CHANGE_THRESHOLD (of 255), dilated by a
    CHANGE_DILATION-pixel square so the region also covers the edges of what moved."""
    x, y = _check(current, goal)
    moved = (np.abs(x - y).max(axis=-1) > CHANGE_THRESHOLD).astype(np.uint8)
    return cv2.dilate(moved, np.ones((CHANGE_DILATION, CHANGE_DILATION), np.uint8)).astype(bool)


def mse(a: np.ndarray, b: np.ndarray, region: np.ndarray | None = None) -> float:
    """Mean squared error on the 0-255 scale, over every pixel and channel (or those in ``region``)."""
    x, y = _check(a, b)
    err = ((x - y) ** 2).mean(axis=-1)
    return float(err.mean() if region is None else err[region].mean())


def psnr_of(err: float) -> float:
    """PSNR in dB of an MSE on the 0-255 scale; infinite for zero error."""
    return math.inf if err == 0 else 10 * math.log10(255.0**2 / err)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """In dB; infinite for identical images."""
    return psnr_of(mse(a, b))


def ssim_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The (H, W) SSIM of every pixel's 11x11 Gaussian window, averaged over the three channels."""
    x, y = _check(a, b)

    def blur(img: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(img, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    mx, my = blur(x), blur(y)
    vx, vy, cxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
    s = ((2 * mx * my + _C1) * (2 * cxy + _C2)) / ((mx * mx + my * my + _C1) * (vx + vy + _C2))
    return s.mean(axis=-1)


def ssim(a: np.ndarray, b: np.ndarray, region: np.ndarray | None = None) -> float:
    """Whole image: the map's mean without the 5-pixel border where the window is not fully inside
    (as scikit-image does). ``region``: the map's mean over the region's pixels, border included (a
    changed region often touches the border; the reflected window there is still a local score)."""
    s = ssim_map(a, b)
    if region is not None:
        return float(s[region].mean())
    pad = 5
    return float(s[pad:-pad, pad:-pad].mean()) if min(s.shape) > 2 * pad else float(s.mean())


PSNR_CAP = 100.0  # dB for an exactly reproduced frame in the per-frame mean, so one cannot dominate it


@dataclass(frozen=True)
class GoalImageScores:
    """One set of frames scored on one region. ``psnr`` is the PSNR of ``mse`` (the mean MSE over
    frames); ``psnr_per_frame_mean`` averages each frame's PSNR instead, which flatters a frame where
    nothing moved (capped at PSNR_CAP). ``pixel_fraction`` is the mean share of each frame's pixels
    in the region. None for a region no frame has."""

    n: int
    mse: float | None
    psnr: float | None
    psnr_per_frame_mean: float | None
    ssim: float | None
    pixel_fraction: float

    def to_json(self) -> dict:
        return {
            "n": self.n,
            "mse": self.mse,
            "psnr": self.psnr,
            "psnr_per_frame_mean": self.psnr_per_frame_mean,
            "ssim": self.ssim,
            "pixel_fraction": self.pixel_fraction,
        }


@dataclass(frozen=True)
class RegionScores:
    """The same frames scored on the full frame and on the changed region (frames whose true goal
    differs nowhere from the current frame are left out of ``changed``)."""

    full: GoalImageScores
    changed: GoalImageScores

    def to_json(self) -> dict:
        return {"full": self.full.to_json(), "changed": self.changed.to_json()}


def _scores(pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]) -> GoalImageScores:
    if not pairs:
        return GoalImageScores(0, None, None, None, None, 0.0)
    errors = [mse(g, t, r) for g, t, r in pairs]
    mean_err = float(np.mean(errors))
    return GoalImageScores(
        n=len(pairs),
        mse=mean_err,
        psnr=psnr_of(mean_err),
        psnr_per_frame_mean=float(np.mean([min(psnr_of(e), PSNR_CAP) for e in errors])),
        ssim=float(np.mean([ssim(g, t, r) for g, t, r in pairs])),
        pixel_fraction=float(np.mean([1.0 if r is None else r.mean() for _, _, r in pairs])),
    )


def score(generated: np.ndarray, truth: np.ndarray, current: np.ndarray) -> RegionScores:
    """Scores of (B, H, W, 3) uint8 goal images against the true goals, on the full frame and on the
    region that changes from the ``current`` frames to the true goals."""
    if not len(generated) == len(truth) == len(current) or len(generated) == 0:
        raise ValueError(
            f"need as many generated, true and current images, at least one; got {len(generated)}, "
            f"{len(truth)}, {len(current)}"
        )
    regions = [changed_region(c, t) for c, t in zip(current, truth, strict=True)]
    full = [(g, t, None) for g, t in zip(generated, truth, strict=True)]
    changed = [(g, t, r) for g, t, r in zip(generated, truth, regions, strict=True) if r.any()]
    return RegionScores(full=_scores(full), changed=_scores(changed))
