"""The locator: a keypose estimate from the current static frame, the instruction and the EE pose only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from grmg.datasets import PolicyDataset
from grmg.episodes import read_episode
from grmg.generation import GenerateConfig, generate
from grmg.images import resize_square
from grmg.policy import Policy, PolicyModel, get_config
from grmg.policy.backbone import load_backbone
from grmg.policy.features import FeatureCache, FeatureWindows, copy_jitters, encode
from grmg.policy.losses import policy_loss, training_forward
from grmg.policy.state import keypose_estimate
from grmg.policy.train_task import PolicyTask, data_config

LOCATE = get_config("tiny-lite0").with_(locator_size=32, w_keypose=0.1, keypose_input=True)
CELLS = 4  # the stride-8 cut at 32 px


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("recordings")
    generate(GenerateConfig(out=out, episodes=2, tasks=("lift_red_block",), image_size=32))
    return out


def _inputs(b: int = 2, t: int = 3, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    states = torch.zeros(b, t, 15)
    states[..., :3] = torch.tensor([0.4, 0.0, 0.25]) + 0.05 * torch.randn(b, t, 3, generator=g)
    states[..., 3] = 1.0
    states[..., 7] = 0.08
    return {
        "static": torch.randn(b, t, 112, 2, 2, generator=g),
        "wrist": torch.randn(b, t, 112, 1, 1, generator=g),
        "states": states,
        "goal": torch.randn(b, 112, 2, 2, generator=g),
        "text": torch.randn(b, 384, generator=g),
        "has_text": torch.ones(b, dtype=torch.bool),
        "locate": torch.randn(b, t, 40, CELLS, CELLS, generator=g),
    }


def test_the_estimate_reads_the_scene_never_the_goal_or_the_other_cameras() -> None:
    model = PolicyModel(LOCATE).eval()
    assert model.keypose_head is None and model.locator is not None
    x = _inputs()
    with torch.no_grad():
        base = model(**x).keypose
        other_goal = model(**{**x, "goal": torch.randn_like(x["goal"])}).keypose
        other_cameras = model(**{**x, "static": x["static"] + 1, "wrist": x["wrist"] - 1}).keypose
        moved = model(**{**x, "locate": x["locate"].roll(1, -1)}).keypose
    assert base.shape == (2, 3, 3)
    torch.testing.assert_close(other_goal, base)
    torch.testing.assert_close(other_cameras, base)
    assert not torch.allclose(moved, base)
    with pytest.raises(ValueError, match="locate features"):
        model(**{k: v for k, v in x.items() if k != "locate"})


def test_the_gripper_command_picks_which_keypose_the_locator_reports() -> None:
    """Open: where the fingers will close; closed: where they will open. Without a command the
    fingers' opening decides, so a caller that does not know the command gets the open estimate at
    the start pose."""
    model = PolicyModel(LOCATE).eval()
    x = _inputs()
    b, t = x["states"].shape[:2]
    with torch.no_grad():
        opened = model(**x, command=torch.ones(b, t)).keypose
        closed = model(**x, command=torch.zeros(b, t)).keypose
        default = model(**x).keypose  # the fingers are fully open in _inputs
        mixed = model(**x, command=torch.tensor([[1.0, 0.0, 1.0], [0.0, 0.0, 1.0]])).keypose
    assert not torch.allclose(opened, closed)
    torch.testing.assert_close(default, opened)
    torch.testing.assert_close(mixed[0, 1], closed[0, 1])
    torch.testing.assert_close(mixed[1, 2], opened[1, 2])


def test_the_keypose_loss_trains_the_locator_alone() -> None:
    model = PolicyModel(LOCATE)
    x = _inputs()
    out = model(**x, command=torch.tensor([[1.0, 1.0, 0.0], [1.0, 0.0, 0.0]]))
    target = torch.zeros(2, 3, 3)
    torch.nn.functional.smooth_l1_loss(out.keypose, target).backward()
    grads = {n for n, p in model.named_parameters() if p.grad is not None and p.grad.abs().sum() > 0}
    assert grads and all(n.startswith("locator.") for n in grads)
    assert any(n.startswith("locator.film") for n in grads)  # the instruction steers the cells


def test_the_locator_learns_where_a_marked_cell_is() -> None:
    """The target keypose is the world position under the one cell whose features differ: after a
    short fit the estimate follows the marked cell to within a few millimetres on fresh draws."""
    torch.manual_seed(0)
    model = PolicyModel(LOCATE)
    optim = torch.optim.Adam(model.locator.parameters(), lr=3e-3)
    background, marked = torch.randn(40), torch.randn(40)  # what any cell and the one marked cell hold

    def draw(n: int, seed: int):
        g = torch.Generator().manual_seed(seed)
        x = _inputs(n, 1, seed)
        cell = torch.randint(0, CELLS * CELLS, (n,), generator=g)
        feats = background[:, None].expand(n, 1, 40, CELLS * CELLS).clone()
        feats[torch.arange(n), 0, :, cell] = marked
        x["locate"] = feats.unflatten(-1, (CELLS, CELLS))
        world = torch.stack([0.3 + 0.05 * (cell // CELLS), -0.1 + 0.05 * (cell % CELLS), torch.full((n,), 0.05)], -1)
        return x, world[:, None]

    for step in range(400):
        x, world = draw(64, step)
        out = model(**x, command=torch.ones(64, 1)).keypose
        loss = torch.nn.functional.smooth_l1_loss(out, (world - x["states"][..., :3]) / LOCATE.keypose_scale)
        optim.zero_grad()
        loss.backward()
        optim.step()
    x, world = draw(256, 10_000)
    with torch.no_grad():
        estimate = keypose_estimate(model(**x, command=torch.ones(256, 1)).keypose, x["states"], LOCATE)
    error = (estimate - world).abs().mean().item()
    assert error < 0.005, error


def test_the_cache_serves_the_static_camera_through_the_stride8_cut(recordings: Path, tmp_path: Path) -> None:
    cache = FeatureCache(tmp_path / "features", LOCATE)
    path = sorted(recordings.glob("*.mcap"))[0]
    episode = read_episode(path)
    features = cache.load(path, episode.meta, len(episode))
    assert features["locate"].shape == (LOCATE.feature_copies, len(episode), 40, CELLS, CELLS)
    s8 = [p for p in (tmp_path / "features").rglob("*.npy") if "efficientnet-lite0-s8-v1" in str(p)]
    assert len(s8) == 1 and ".static." in s8[0].name
    frames = np.stack([resize_square(f, LOCATE.locator_size) for f in episode.images["static"]])
    np.testing.assert_array_equal(features["locate"][0], encode(load_backbone("efficientnet-lite0-s8"), frames))
    # An encoder on the same cut and size shares the file instead of writing a second one.
    shared = LOCATE.with_(backbone="efficientnet-lite0-s8", static_size=32, goal_size=32)
    both = FeatureCache(tmp_path / "features", shared).load(path, episode.meta, len(episode))
    assert np.shares_memory(both["locate"], both["static"]) or both["locate"] is both["static"]

    windows = PolicyDataset.from_folder(recordings, config=data_config(LOCATE))
    ds = FeatureWindows(windows, cache)
    sample = ds[len(ds) - 1]
    e, s = (int(v) for v in windows.index[len(ds) - 1])
    steps = np.minimum(s + np.arange(LOCATE.history), windows.episodes[e].length - 1)
    np.testing.assert_array_equal(sample["locate"], ds.features[e]["locate"][sample["copy"], steps])
    jitter = copy_jitters(windows.episodes[e].meta, LOCATE.feature_copies)[sample["copy"]]
    np.testing.assert_array_equal(sample["locate_shift"], jitter.shift(LOCATE.locator_size))  # the copy's own
    assert "locate" not in FeatureWindows(windows, FeatureCache(tmp_path / "f2", get_config("tiny-lite0")))[0]


def test_training_and_the_agent_feed_the_locator(recordings: Path, tmp_path: Path) -> None:
    task = PolicyTask(recordings, LOCATE, feature_dir=tmp_path / "f", progress=False)
    ds = task.dataset()
    batch = task.collate([ds[0], ds[1]])
    model = task.build_model()
    total, terms = policy_loss(training_forward(model, batch, LOCATE), batch, LOCATE)
    assert torch.isfinite(total) and terms["keypose"] > 0

    policy = Policy(model.eval())
    episode = read_episode(sorted(recordings.glob("*.mcap"))[0])
    static, wrist, states = episode.images["static"][:2], episode.images["wrist"][:2], episode.states[:2]
    policy.act(static, wrist, states, "lift the red block", static[-1])
    seen = policy.last_keypose.copy()
    policy.act(static, wrist, states, "lift the red block", np.zeros_like(static[-1]))
    np.testing.assert_allclose(policy.last_keypose, seen, atol=1e-6)  # another goal: the same estimate
    policy.act(static[:, ::-1].copy(), wrist, states, "lift the red block", static[-1])
    assert not np.allclose(policy.last_keypose, seen)


def test_a_given_keypose_leaves_the_locator_unrun(recordings: Path, tmp_path: Path) -> None:
    """On an agent's latched steps the keypose is given, so the locator's estimate would go unused:
    the model then needs no locate features and its actions are those it gives with them, and
    `Policy.act` neither computes them nor runs the locator. Without either, the model refuses."""
    task = PolicyTask(recordings, LOCATE, feature_dir=tmp_path / "f", progress=False)
    ds = task.dataset()
    batch = task.collate([ds[0], ds[1]])
    model = task.build_model().eval()
    inputs = [batch[k] for k in ("static", "wrist", "states", "goal", "text", "has_text")]
    noise = torch.zeros(2, batch["states"].shape[1], LOCATE.latent)
    with torch.no_grad():
        kept, skipped = (
            model(*inputs, latent_noise=noise, keypose=batch["keypose"], locate=locate)
            for locate in (batch["locate"], None)
        )
    assert kept.located is not None and skipped.located is None
    torch.testing.assert_close(skipped.arm, kept.arm)
    torch.testing.assert_close(skipped.gripper_logit, kept.gripper_logit)
    with pytest.raises(ValueError, match="locate features or a keypose"):
        model(*inputs)

    calls: list[int] = []
    model.locator.register_forward_hook(lambda *_: calls.append(1))
    policy = Policy(model)
    episode = read_episode(sorted(recordings.glob("*.mcap"))[0])
    static, wrist, states = episode.images["static"][:2], episode.images["wrist"][:2], episode.states[:2]
    policy.act(static, wrist, states, "lift the red block", static[-1])
    first = len(calls)  # a first step: one pass or two (the next test says when)
    assert first in (1, 2) and policy.last_keypose is not None
    policy.act(static, wrist, states, "lift the red block", static[-1], keypose=policy.last_keypose, command=1.0)
    assert len(calls) == first and policy.last_keypose is None


def test_a_first_step_is_located_for_the_command_it_issues(recordings: Path, tmp_path: Path) -> None:
    """A door or drawer task closes the fingers at its first step while they are still open. Told no
    command, the policy gives the estimate for the command its own first pass issues, not for the
    fingers' opening (the estimate the agent then latches for the whole task). Only a first pass
    that issues another command than the fingers' opening runs a second one."""
    model = PolicyTask(recordings, LOCATE, feature_dir=tmp_path / "f", progress=False).build_model().eval()
    calls: list[int] = []
    model.locator.register_forward_hook(lambda *_: calls.append(1))
    policy = Policy(model)
    episode = read_episode(sorted(recordings.glob("*.mcap"))[0])
    static, wrist, states = episode.images["static"][:1], episode.images["wrist"][:1], episode.states[:1]
    assert states[0, 7] > 0.5 * LOCATE.gripper_scale  # the fingers start open
    estimates = {}
    for bias, name in ((-20.0, "closes"), (20.0, "stays open")):
        with torch.no_grad():
            model.action_head.gripper.bias.fill_(bias)
        calls.clear()
        chunk, _ = policy.act(static, wrist, states, "open the drawer", static[-1])
        estimates[name] = policy.last_keypose.copy()
        assert chunk[0, 6] == (0.0 if name == "closes" else 1.0)
        assert len(calls) == (2 if name == "closes" else 1)
        for command in (0.0, 1.0):
            policy.act(static, wrist, states, "open the drawer", static[-1], command=command)
            estimates[command] = policy.last_keypose.copy()
        np.testing.assert_allclose(estimates[name], estimates[0.0 if name == "closes" else 1.0], atol=1e-6)
    assert not np.allclose(estimates[0.0], estimates[1.0])


def test_a_locator_needs_its_loss_and_a_backbone() -> None:
    with pytest.raises(ValueError, match="locator_size needs w_keypose"):
        get_config("tiny-lite0").with_(locator_size=32)
    with pytest.raises(ValueError, match="locator_size needs"):
        get_config("tiny").with_(locator_size=32, w_keypose=0.1)


def test_the_locator_stage_trains_only_a_locator_on_a_trained_policy(recordings: Path, tmp_path: Path) -> None:
    from grmg.checkpoint import load_checkpoint
    from grmg.cli import main as cli_main

    base = ["train", "policy", "--data", str(recordings), "--config", "tiny-lite0", "--quiet", "--batch-size", "4"]
    keypose = ["--set", "w_keypose=0.1", "--set", "keypose_input=true"]
    assert cli_main([*base, "--out", str(tmp_path / "policy"), "--steps", "2", *keypose]) == 0
    locator = [*base, *keypose, "--set", "locator_size=32", "--stage", "locator"]
    init = ["--init", str(tmp_path / "policy")]
    with pytest.raises(SystemExit, match="--stage locator trains a locator"):
        cli_main([*base, *keypose, "--stage", "locator", "--out", str(tmp_path / "x"), *init])
    with pytest.raises(SystemExit, match="on a trained policy"):
        cli_main([*locator, "--out", str(tmp_path / "x")])
    assert cli_main([*locator, "--out", str(tmp_path / "loc"), "--steps", "3", *init]) == 0
    _, before = load_checkpoint(tmp_path / "policy")
    saved, after = load_checkpoint(tmp_path / "loc")
    assert saved["model"]["locator_size"] == 32 and saved["train"]["lr"] == 3e-3  # the stage's own settings
    assert not any(k.startswith("keypose_head.") for k in after)  # the locator replaces the head
    for name, weight in after.items():
        if not name.startswith("locator."):
            assert torch.equal(weight, before[name]), name  # the policy is untouched
    fresh = PolicyModel(LOCATE).locator.state_dict()
    assert any(not torch.equal(after[f"locator.{k}"], v) for k, v in fresh.items())  # the locator trained
    Policy.load(tmp_path / "loc")  # and the agent loads it
    wider = [*locator[:-4], "--set", "locator_size=32", "--set", "d_model=64", "--stage", "locator"]
    with pytest.raises(SystemExit, match="do not fit this model config"):
        cli_main([*wider, "--out", str(tmp_path / "y"), "--steps", "1", *init])
