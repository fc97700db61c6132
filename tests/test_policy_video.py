"""The policy's video stage (`grmg train policy --stage video`) on real recordings: it trains on
episodes without actions, only the objectives that need none reach the weights, and its checkpoint
starts the action stages."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from _policy_fit import fit_batch, handful

from grmg.checkpoint import load_checkpoint
from grmg.cli import main as cli_main
from grmg.episodes.video import import_video
from grmg.generation import GenerateConfig, generate
from grmg.policy import PolicyModel, get_config
from grmg.policy.losses import policy_loss, training_forward
from grmg.policy.train_task import PolicyTask

TINY = get_config("tiny")
TASKS = ("open_drawer", "turn_on_light")
ACTION_TERMS = ("arm", "gripper", "kl")


@pytest.fixture(scope="module")
def videos(tmp_path_factory) -> Path:
    """A folder of no_action episodes only: hand-embodiment videos (the simulator's stand-in for human
    videos, with states) and an imported image sequence (no states, a black wrist view)."""
    out = tmp_path_factory.mktemp("videos")
    generate(GenerateConfig(out=out, episodes=4, tasks=TASKS, embodiment="hand", image_size=16, seed=5))
    pictures = tmp_path_factory.mktemp("pictures")
    for i in range(12):  # a bright square sliding over a dark background
        frame = np.full((32, 32, 3), 40, np.uint8)
        frame[8:20, 2 * i : 2 * i + 8] = (250, 200, 60)
        cv2.imwrite(str(pictures / f"{i:02d}.png"), frame)
    import_video(pictures, "slide the block right", out, image_size=16)
    return out


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demos")
    generate(GenerateConfig(out=out, episodes=2, tasks=TASKS, image_size=16, seed=11))
    return out


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_video_stage_takes_no_action_episodes_and_its_loss_falls(videos: Path) -> None:
    with pytest.raises(ValueError, match="no episodes with annotation full, no_text"):
        PolicyTask(videos, TINY, stage="pretrain").dataset()
    task = PolicyTask(videos, TINY, stage="video")
    ds = task.dataset()
    assert {e.meta.annotation for e in ds.episodes} == {"no_action"} and len(ds.episodes) == 5
    assert sorted(e.meta.embodiment for e in ds.episodes) == ["hand"] * 4 + ["video"]
    assert any(e.states is None for e in ds.episodes)
    batch = handful(task)
    assert not batch["action_mask"].any() and batch["progress_mask"].any() and batch["future_static_mask"].any()
    history = fit_batch(TINY, batch, steps=60)
    first, last = history[0], history[-1]
    assert all(h[k] == 0.0 for h in history for k in ACTION_TERMS)
    assert last["total"] < first["total"] / 2
    assert last["future_static"] < 0.8 * first["future_static"] and last["progress"] < first["progress"] / 5


def test_a_videos_black_wrist_view_is_not_learnt_from(videos: Path) -> None:
    """An imported video's wrist channel is black: its samples keep the static frames' loss and mask
    the wrist frames' out; a hand video has a real wrist camera and keeps both."""
    ds = PolicyTask(videos, TINY, stage="video").dataset()
    by_embodiment: dict[str, list[dict]] = {}
    for i in range(len(ds)):
        sample = ds[i]
        by_embodiment.setdefault(ds.episodes[int(ds.index[i][0])].meta.embodiment, []).append(sample)
    video = by_embodiment["video"]
    assert any(s["future_static_mask"].any() for s in video)
    assert not any(s["future_wrist_mask"].any() or s["wrist"].any() for s in video)  # black, so masked
    for sample in by_embodiment["hand"]:
        assert np.array_equal(sample["future_wrist_mask"], sample["future_static_mask"])
        assert sample["wrist"].any()


def test_video_samples_ignore_actions_and_states(demos: Path) -> None:
    """On episodes that do have actions, the video stage serves none (zeros, masked, and one constant
    state), and perturbing a video batch's actions leaves its loss and every gradient unchanged, while
    the same perturbation moves the pretrain stage's loss (control)."""
    video, pretrain = (handful(PolicyTask(demos, TINY, stage=s)) for s in ("video", "pretrain"))
    assert video["episode"] == pretrain["episode"] and torch.equal(video["static"], pretrain["static"])
    assert (video["actions"] == 0).all() and not video["action_mask"].any()
    assert (video["states"] == video["states"][:1, :1]).all()  # one constant state: no robot information
    torch.manual_seed(0)
    model = PolicyModel(TINY).train()

    def loss_and_grads(batch: dict) -> tuple[torch.Tensor, dict, dict]:
        model.zero_grad()
        total, terms = policy_loss(training_forward(model, batch, TINY), batch, TINY)
        total.backward()
        return total.detach(), terms, {n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None}

    def perturbed(batch: dict) -> dict:
        g = torch.Generator().manual_seed(1)
        return batch | {"actions": batch["actions"] + torch.randn(batch["actions"].shape, generator=g)}

    total, terms, grads = loss_and_grads(video)
    assert all(terms[k] == 0 for k in ACTION_TERMS) and terms["future_static"] > 0
    assert all((g == 0).all() for n, g in grads.items() if n.startswith("action_head."))
    total2, _, grads2 = loss_and_grads(perturbed(video))
    assert torch.equal(total, total2) and all(torch.equal(grads[n], grads2[n]) for n in grads)
    base, _, _ = loss_and_grads(pretrain)
    assert not torch.allclose(base, loss_and_grads(perturbed(pretrain))[0])


def _train(data: Path, out: Path, *extra: str) -> Path:
    args = ["train", "policy", "--data", str(data), "--out", str(out), "--config", "tiny", "--quiet"]
    assert cli_main([*args, "--steps", "4", "--batch-size", "4", "--ckpt-every", "4", *extra]) == 0
    return out / "checkpoints" / "step_00000004"


def test_init_from_the_video_stage_carries_its_image_encoder(videos: Path, demos: Path, tmp_path: Path) -> None:
    ckpt = _train(videos, tmp_path / "video", "--stage", "video")
    config, weights = load_checkpoint(ckpt)
    assert config["task"] == "policy" and config["step"] == 4
    encoder = {k: v for k, v in weights.items() if k.startswith("images.")}
    torch.manual_seed(0)
    fresh = PolicyModel(TINY).state_dict()
    assert any(not torch.equal(fresh[k], v) for k, v in encoder.items())  # the stage trained the encoder
    start = PolicyTask(demos, TINY, stage="finetune", init=ckpt).build_model().state_dict()
    assert encoder and all(torch.equal(start[k], v) for k, v in encoder.items())
    run = tmp_path / "video"  # --init takes the run folder too
    _, tuned = load_checkpoint(_train(demos, tmp_path / "fine", "--stage", "finetune", "--init", str(run)))
    moved = [k for k in encoder if not torch.equal(tuned[k], encoder[k])]
    assert moved and np.isfinite([v.abs().max().item() for v in tuned.values()]).all()
