"""Goal image metrics against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from grmg.evaluation.goal_metrics import mse, psnr, score, ssim


def flat(value: int, size: int = 32) -> np.ndarray:
    return np.full((size, size, 3), value, np.uint8)


def test_identical_images() -> None:
    img = np.random.default_rng(0).integers(0, 256, (32, 32, 3), dtype=np.uint8)
    assert mse(img, img) == 0 and psnr(img, img) == math.inf and ssim(img, img) == pytest.approx(1.0)


def test_flat_images_have_closed_forms() -> None:
    a, b = flat(100), flat(120)
    assert mse(a, b) == 400
    assert psnr(a, b) == pytest.approx(10 * math.log10(255**2 / 400))
    c1 = (0.01 * 255) ** 2  # no variance: SSIM is the luminance term alone
    assert ssim(a, b) == pytest.approx((2 * 100 * 120 + c1) / (100**2 + 120**2 + c1))


def test_structure_matters_more_than_brightness() -> None:
    rng = np.random.default_rng(1)
    img = rng.integers(40, 200, (64, 64, 3), dtype=np.uint8)
    brighter = (img.astype(int) + 10).astype(np.uint8)
    shuffled = rng.permutation(img.reshape(-1, 3)).reshape(img.shape)
    assert ssim(img, brighter) > 0.9 > 0.2 > ssim(img, shuffled)


def test_batch_scores_and_errors() -> None:
    gen = np.stack([flat(100), flat(50)])
    truth = np.stack([flat(110), flat(50)])
    s = score(gen, truth)
    assert s.n == 2 and s.mse == pytest.approx(50.0)
    assert s.psnr == pytest.approx((10 * math.log10(255**2 / 100) + 100.0) / 2)  # identical pair capped at 100 dB
    with pytest.raises(ValueError, match="as many"):
        score(gen, truth[:1])
    with pytest.raises(ValueError, match="H, W, 3"):
        mse(flat(1)[..., 0], flat(1)[..., 0])
