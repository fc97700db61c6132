"""The ``cells`` locator: a mixture over the static camera's cells, each on the camera ray through it."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from grmg.policy import PolicyModel, get_config
from grmg.policy.feature_encoder import cell_grid
from grmg.policy.features import Jitter
from grmg.policy.locator import CellLocator, Locator, cast_rays
from grmg.policy.losses import mixture_nll
from grmg.policy.state import keypose_estimate, keypose_target
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.expert import BLOCK_HALF

KEYPOINTS = get_config("tiny-lite0").with_(locator_size=32, w_keypose=0.1, keypose_input=True)
CELLS = KEYPOINTS.with_(locator_head="cells")
M = 4  # the stride-8 cut at 32 px


def test_a_cell_ray_meets_the_block_its_pixels_show() -> None:
    """The rays come from the scene's camera: cast through the pixels a rendered block covers, at the
    block's height, they land on the block."""
    env = TabletopEnv(EnvConfig(variant="A", render=True, image_size=128))
    env.reset(3)
    image = env.observe().images["static"].astype(int)
    for colour, channel in (("red", 0), ("green", 1), ("blue", 2)):
        others = [c for c in range(3) if c != channel]
        mask = (image[..., channel] > 180) & (image[..., others] < 120).all(-1)
        count, _, stats, centres = cv2.connectedComponentsWithStats(mask.astype(np.uint8))
        blobs = [centres[i] for i in range(1, count) if stats[i, cv2.CC_STAT_AREA] >= 8]  # the block, a button
        # seen from above, a block is mostly its top face
        uv = torch.tensor(np.array(blobs) + 0.5, dtype=torch.float64) / 64 - 1
        world = cast_rays(uv, torch.full((len(blobs),), 2 * BLOCK_HALF, dtype=torch.float64)).numpy()
        truth = env.world_state().blocks[colour].pos
        errors = np.linalg.norm(world[:, :2] - truth[:2], axis=1)
        assert errors.min() < 0.006, (colour, world, truth)


def test_a_shifted_copy_is_cast_through_the_pixels_it_shows() -> None:
    frame = np.zeros((1, 32, 32, 3), np.uint8)
    frame[0, 10, 20] = 255
    for dy, dx in ((4, -8), (-6, 6), (0, 0)):
        jitter = Jitter(dy, dx)
        moved = jitter.apply(frame)[0, ..., 0]
        row, col = (int(v[0]) for v in np.nonzero(moved == moved.max()))
        shifted_uv = np.array([(col + 0.5) / 16 - 1, (row + 0.5) / 16 - 1])
        np.testing.assert_allclose(shifted_uv + jitter.shift(32), [(20 + 0.5) / 16 - 1, (10 + 0.5) / 16 - 1])


def _inputs(n: int, seed: int) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """Scenes with two cells marked alike; the demonstration's keypose is under one of them, drawn
    at random, as stacking's top block is. Returns the inputs and (n, 2, 3) both candidates."""
    g = torch.Generator().manual_seed(seed)
    fixed = torch.Generator().manual_seed(1)
    background, marked = torch.randn(40, generator=fixed), torch.randn(40, generator=fixed)
    cells = torch.stack([torch.randperm(M * M, generator=g)[:2] for _ in range(n)])  # (n, 2)
    feats = background[:, None].expand(n, 1, 40, M * M).clone()
    for k in range(2):
        feats[torch.arange(n), 0, :, cells[:, k]] = marked
    states = torch.zeros(n, 1, 15)
    states[..., :3] = torch.tensor([0.45, 0.0, 0.3])
    states[..., 3] = 1.0
    states[..., 7] = 0.08
    uv = cell_grid(M, states)[cells]  # (n, 2, 2)
    candidates = cast_rays(uv, torch.full((n, 2), 0.05))
    x = {
        "features": feats.unflatten(-1, (M, M)),
        "text": torch.zeros(n, 384),
        "has_text": torch.ones(n, dtype=torch.bool),
        "states": states,
        "command": torch.ones(n, 1),
    }
    return x, candidates


@pytest.mark.parametrize("head", ["cells", "keypoints"])
def test_where_demonstrations_choose_between_two_blocks_the_cells_pick_one(head: str) -> None:
    """Trained on the same draws, the mixture's estimate lands on one of the two candidates; the
    keypoints' regression learns their mean, which is neither."""
    torch.manual_seed(0)
    locator = CellLocator(CELLS) if head == "cells" else Locator(KEYPOINTS)
    optim = torch.optim.Adam(locator.parameters(), lr=3e-3)
    for step in range(300):
        x, candidates = _inputs(64, step)
        pick = torch.randint(0, 2, (64,), generator=torch.Generator().manual_seed(10_000 + step))
        world = candidates[torch.arange(64), pick][:, None]  # (64, 1, 3)
        target = keypose_target(world, x["states"], CELLS)
        located = locator(**x)
        if head == "cells":
            loss = mixture_nll(located, target).mean()
        else:
            loss = torch.nn.functional.smooth_l1_loss(located.estimate, target)
        optim.zero_grad()
        loss.backward()
        optim.step()
    x, candidates = _inputs(256, 99_999)
    with torch.no_grad():
        estimate = keypose_estimate(locator(**x).estimate, x["states"], CELLS)[:, 0]  # (256, 3)
    nearest = (estimate[:, None] - candidates).norm(dim=-1).min(1).values
    apart = (candidates[:, 0] - candidates[:, 1]).norm(dim=-1)
    on_one = (nearest < 0.25 * apart).float().mean().item()
    if head == "cells":
        assert on_one > 0.9, on_one
    else:
        assert on_one < 0.5, on_one


def test_the_policy_carries_the_mixture_and_its_loss_takes_it() -> None:
    model = PolicyModel(CELLS).eval()
    assert isinstance(model.locator, CellLocator)
    x, _ = _inputs(2, 0)
    g = torch.Generator().manual_seed(0)
    out = model(
        torch.randn(2, 1, 112, 2, 2, generator=g),
        torch.randn(2, 1, 112, 1, 1, generator=g),
        x["states"],
        torch.randn(2, 112, 2, 2, generator=g),
        x["text"],
        x["has_text"],
        locate=x["features"],
    )
    assert out.located is not None and out.located.means.shape == (2, 1, M * M, 3)
    best = out.located.log_weights.argmax(-1)
    torch.testing.assert_close(out.keypose[:, 0], out.located.means[torch.arange(2), 0, best[:, 0]])
    torch.testing.assert_close(out.located.log_weights.exp().sum(-1), torch.ones(2, 1))


def test_an_unknown_locator_head_is_refused() -> None:
    with pytest.raises(ValueError, match="locator_head must be one of"):
        KEYPOINTS.with_(locator_head="heatmap")
