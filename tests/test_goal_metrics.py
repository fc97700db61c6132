"""Goal image metrics against values computed by hand, the changed region on hand-made images."""

from __future__ import annotations

import math

import numpy as np
import pytest

from grmg.evaluation.goal_metrics import changed_region, mse, psnr, score, ssim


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


def test_changed_region_is_the_dilated_set_of_pixels_that_move_more_than_25() -> None:
    current = flat(100, 16)
    goal = current.copy()
    goal[8, 8, 2] = 126  # one channel 26 above: changed
    goal[2, 13, 0] = 125  # exactly 25: not changed
    goal[0, 0] = 74  # every channel 26 below, in the corner: the square is cut at the border
    region = changed_region(current, goal)
    expected = np.zeros((16, 16), bool)
    expected[6:11, 6:11] = True
    expected[0:3, 0:3] = True
    assert np.array_equal(region, expected)
    assert not changed_region(current, current).any()
    assert np.array_equal(changed_region(goal, current), region)  # symmetric in the two frames


def test_full_and_changed_scores_of_hand_made_frames() -> None:
    """Frame 0: a 1-pixel change copied wrongly; frame 1: nothing moves (left out of the changed score)."""
    current = np.stack([flat(100, 16), flat(100, 16)])
    truth = current.copy()
    truth[0, 8, 8] = 200
    generated = current.copy()
    generated[0, 6:11, 6:11] = 110  # wrong by 10 inside the region, and by 90 on the changed pixel
    s = score(generated, truth, current)
    region_err = (24 * 10**2 + 90**2) / 25
    assert s.changed.n == 1 and s.changed.mse == pytest.approx(region_err)
    assert s.changed.psnr == pytest.approx(10 * math.log10(255**2 / region_err))
    assert s.changed.pixel_fraction == pytest.approx(25 / 256)
    assert s.full.n == 2 and s.full.mse == pytest.approx(region_err * 25 / 256 / 2)
    # PSNR of the mean MSE, not the mean of the frames' PSNR (which the exact frame 1 would inflate).
    assert s.full.psnr == pytest.approx(10 * math.log10(255**2 / s.full.mse))
    frame0 = 10 * math.log10(255**2 / (region_err * 25 / 256))
    assert s.full.psnr_per_frame_mean == pytest.approx((frame0 + 100.0) / 2)
    assert s.changed.ssim < s.full.ssim < 1
    copy = score(current, truth, current)
    assert copy.changed.mse == pytest.approx(100**2 / 25)  # the one pixel, all three channels off by 100
    nothing = score(current[1:], truth[1:], current[1:])
    assert nothing.changed.n == 0 and nothing.changed.to_json()["psnr"] is None and nothing.full.psnr == math.inf


def test_batch_scores_and_errors() -> None:
    gen = np.stack([flat(100), flat(50)])
    truth = np.stack([flat(110), flat(50)])
    s = score(gen, truth, truth).full
    assert s.n == 2 and s.mse == pytest.approx(50.0)
    assert s.psnr == pytest.approx(10 * math.log10(255**2 / 50))
    assert s.psnr_per_frame_mean == pytest.approx((10 * math.log10(255**2 / 100) + 100.0) / 2)  # exact pair: 100 dB
    with pytest.raises(ValueError, match="as many"):
        score(gen, truth[:1], truth[:1])
    with pytest.raises(ValueError, match="H, W, 3"):
        mse(flat(1)[..., 0], flat(1)[..., 0])
