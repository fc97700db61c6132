"""The policy's building blocks against hand computations: token mask, relative state, action
scaling, KL, patch targets, image shift, config round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from grmg.policy.config import CONFIGS, PolicyConfig, get_config
from grmg.policy.cvae import kl_to_standard_normal
from grmg.policy.heads import normalised_patches, patchify
from grmg.policy.image_encoder import random_shift
from grmg.policy.mask import TokenLayout
from grmg.policy.state import normalise_arm, relative_state, to_env_actions
from grmg.sim.rotations import euler_to_mat, mat_to_quat, rot_x, rot_z

CFG = PolicyConfig()


def test_mask_by_hand() -> None:
    # goal 1 token, then per step: text, state, static, wrist, act, obs, prog (7 slots); 2 steps.
    layout = TokenLayout(goal_tokens=1, image_tokens=1, obs_tokens=1)
    assert layout.slots == ("text", "state", "static", "wrist", "act", "obs", "prog")
    m = layout.attention_mask(2).int().numpy()
    goal = [1] + [0] * 14
    step0_inputs = [1] + [1, 1, 1, 1, 0, 0, 0] + [0] * 7
    step1_inputs = [1] + [1, 1, 1, 1, 0, 0, 0] + [1, 1, 1, 1, 0, 0, 0]
    expected = [goal] + [step0_inputs] * 7 + [step1_inputs] * 7
    assert m.tolist() == expected


@pytest.mark.parametrize("goal_tokens", [0, 3])
def test_mask_rules(goal_tokens: int) -> None:
    layout = TokenLayout(goal_tokens=goal_tokens, image_tokens=2, obs_tokens=2)
    steps = 4
    m = layout.attention_mask(steps)
    step, query = layout.token_steps(steps), layout.token_is_query(steps)
    assert m.shape == (layout.length(steps),) * 2
    assert not m[:, query].any()  # nothing attends to a query token, not even the query itself
    assert m[:, :goal_tokens].all()  # every token sees the goal
    assert not m[:goal_tokens, goal_tokens:].any()  # the goal sees only itself
    later = step[None, :] > step[:, None]
    assert not (m & later).any()  # no token sees a later step
    assert m.any(1).all()  # every row attends to something (no NaN rows)
    inputs_same_or_earlier = ~query[None, :] & (step[None, :] <= step[:, None])
    assert torch.equal(m, inputs_same_or_earlier)
    # The mask for fewer steps is the prefix block of the full one (what T < h inference relies on).
    short = layout.attention_mask(2)
    assert torch.equal(short, m[: layout.length(2), : layout.length(2)])


def _state(pos, rot, width: float) -> np.ndarray:
    return np.concatenate([pos, mat_to_quat(rot), [width], np.zeros(7)]).astype(np.float32)


def test_relative_state_by_hand() -> None:
    r0 = rot_z(np.pi / 2)  # first EE frame: x axis along world +y
    a = 0.3
    states = np.stack(
        [
            _state([0.4, 0.0, 0.2], r0, 0.08),
            _state([0.5, 0.0, 0.2], r0, 0.04),  # moved +10 cm along world x = EE -y
            _state([0.4, 0.0, 0.25], r0 @ rot_x(a), 0.0),  # up 5 cm, rolled by a about the EE x axis
        ]
    )
    rel = relative_state(torch.from_numpy(states)[None], CFG)[0].numpy()
    ident6 = [1, 0, 0, 0, 1, 0]
    assert np.allclose(rel[0], [0, 0, 0, *ident6, 1.0], atol=1e-6)
    assert np.allclose(rel[1], [0, -1.0, 0, *ident6, 0.5], atol=1e-5)
    # world +z is EE +z here (r0 only turns about z); roll a: columns (1,0,0) and (0, cos a, sin a)
    assert np.allclose(rel[2], [0, 0, 0.5, 1, 0, 0, 0, np.cos(a), np.sin(a), 0.0], atol=1e-5)


def test_relative_state_ignores_where_the_window_starts() -> None:
    rng = np.random.default_rng(0)
    rots = [euler_to_mat(rng.uniform(-1, 1, 3)) for _ in range(4)]
    pos = rng.uniform(-0.3, 0.3, (4, 3))
    states = np.stack([_state(p, r, 0.05) for p, r in zip(pos, rots, strict=True)])
    # The same motion started from another pose (everything pre-multiplied by a rigid transform).
    g_rot, g_pos = euler_to_mat([0.3, -0.5, 2.0]), np.array([0.1, -0.2, 0.05])
    moved = np.stack([_state(g_rot @ p + g_pos, g_rot @ r, 0.05) for p, r in zip(pos, rots, strict=True)])
    a, b = (relative_state(torch.from_numpy(s)[None], CFG) for s in (states, moved))
    assert torch.allclose(a, b, atol=1e-5)
    with pytest.raises(ValueError, match="15 values"):
        relative_state(torch.zeros(1, 2, 14), CFG)


def test_action_scaling_by_hand() -> None:
    env = torch.tensor([[0.05, -0.025, 0.0, 0.3, -0.15, 0.06, 1.0]])
    assert torch.allclose(normalise_arm(env, CFG), torch.tensor([[1.0, -0.5, 0.0, 1.0, -0.5, 0.2]]))
    logits = torch.tensor([2.0, -0.1])
    back = to_env_actions(normalise_arm(env, CFG).expand(2, -1), logits, CFG)
    assert torch.allclose(back[:, :6], env[:, :6].expand(2, -1))
    assert back[:, 6].tolist() == [1.0, 0.0]  # open above probability 0.5, closed below
    # The yaw's own scale changes the yaw alone, and the round trip still gives the env action back.
    yawed = CFG.with_(action_yaw_scale=0.06)
    assert torch.allclose(normalise_arm(env, yawed), torch.tensor([[1.0, -0.5, 0.0, 1.0, -0.5, 1.0]]))
    assert torch.allclose(to_env_actions(normalise_arm(env, yawed), logits[:1], yawed)[:, :6], env[:, :6])


def test_kl_formula() -> None:
    mu, logvar = torch.randn(5, 8), torch.randn(5, 8)
    q = torch.distributions.Normal(mu, (0.5 * logvar).exp())
    p = torch.distributions.Normal(torch.zeros(8), torch.ones(8))
    assert torch.allclose(kl_to_standard_normal(mu, logvar), torch.distributions.kl_divergence(q, p).sum(-1), atol=1e-5)
    assert kl_to_standard_normal(torch.zeros(3, 4), torch.zeros(3, 4)).abs().max() == 0


def test_patch_targets() -> None:
    img = torch.arange(2 * 3 * 4 * 4).reshape(2, 3, 4, 4).to(torch.uint8)
    p = patchify(img, 2)
    assert p.shape == (2, 4, 12)
    # patch 1 (top-right) of image 0: rows 0-1, cols 2-3, channel-last inside the patch
    by_hand = img[0, :, 0:2, 2:4].permute(1, 2, 0).reshape(-1)
    assert torch.equal(p[0, 1], by_hand)
    t = normalised_patches(img, 2)
    assert torch.allclose(t.mean(-1), torch.zeros(2, 4), atol=1e-5)
    assert torch.allclose(t.std(-1, unbiased=False), torch.ones(2, 4), atol=1e-3)


def test_random_shift_keeps_a_rows_images_aligned() -> None:
    torch.manual_seed(0)
    base = torch.randint(0, 255, (3, 1, 3, 8, 8), dtype=torch.uint8)
    images = base.expand(-1, 4, -1, -1, -1).contiguous()  # four identical images per row
    out = random_shift(images, 2)
    assert out.dtype == torch.uint8 and out.shape == images.shape
    assert all(torch.equal(out[:, i], out[:, 0]) for i in range(4))  # one shift per row
    assert not torch.equal(out, images)  # and some row did move
    assert torch.equal(random_shift(images, 0), images)


def test_config_json_round_trip_and_errors() -> None:
    for cfg in CONFIGS.values():
        assert PolicyConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(ValueError, match="unknown PolicyConfig field"):
        PolicyConfig.from_json({**CFG.to_json(), "layer": 3})
    with pytest.raises(ValueError, match="patch=7 must divide"):
        PolicyConfig(patch=7)
    with pytest.raises(ValueError, match="unknown policy config"):
        get_config("huge")


def test_config_settings_from_the_command_line() -> None:
    changed = CFG.with_settings(["wrist_size=96", "film=false", "w_gripper=0.3"])
    assert (changed.wrist_size, changed.film, changed.w_gripper) == (96, False, 0.3)
    assert changed.with_(wrist_size=CFG.wrist_size, film=CFG.film, w_gripper=CFG.w_gripper) == CFG
    with pytest.raises(ValueError, match="'nope=1': expected FIELD=VALUE"):
        CFG.with_settings(["nope=1"])
    with pytest.raises(ValueError, match="'chunk=x': expected a value of type int"):
        CFG.with_settings(["chunk=x"])
    with pytest.raises(ValueError, match="expected true or false"):
        CFG.with_settings(["film=maybe"])
    with pytest.raises(ValueError, match="chunk must be at least 1"):
        CFG.with_settings(["chunk=0"])
