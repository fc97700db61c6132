"""The policy trained from real recordings: scripted-expert episodes written by `grmg data generate`'s
code, read back as MCAP, embedded by the real MiniLM, trained by the shared Trainer through the CLI,
loaded back from its checkpoint folder and run through the public `Policy.act`."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from _policy_fit import fit_batch, handful
from torch.utils.data import Subset

from grmg.checkpoint import load_checkpoint, save_model_checkpoint
from grmg.cli import main as cli_main
from grmg.datasets import PolicyDataset
from grmg.generation import GenerateConfig, generate
from grmg.policy import Policy, get_config
from grmg.policy.state import to_env_actions
from grmg.policy.train_task import PolicyTask, data_config
from grmg.text import get_text_encoder

TINY = get_config("tiny")
TASKS = ("open_drawer", "close_drawer", "turn_on_light")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("recordings")
    generate(GenerateConfig(out=out, episodes=3, tasks=TASKS, image_size=32))
    generate(GenerateConfig(out=out, episodes=1, tasks=TASKS[:1], annotation="no_text", image_size=32, seed=7))
    generate(GenerateConfig(out=out, episodes=1, tasks=TASKS[:1], embodiment="hand", image_size=32, seed=9))
    return out


@pytest.fixture(scope="module")
def one_thread():
    """Tiny models run several times faster on one thread than two when the cores are shared."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def annotations(ds: PolicyDataset) -> list[str]:
    return sorted(e.meta.annotation for e in ds.episodes)


def test_stages_select_their_episodes(recordings: Path) -> None:
    pretrain = PolicyTask(recordings, TINY, stage="pretrain").dataset()
    finetune = PolicyTask(recordings, TINY, stage="finetune").dataset()
    assert annotations(pretrain) == ["full", "full", "full", "no_text"]  # never the no_action (hand) episode
    assert annotations(finetune) == ["full", "full", "full"]
    assert pretrain[0]["static"].shape == (TINY.history, 3, TINY.image_size, TINY.image_size)
    assert pretrain.config == data_config(TINY)
    scarce = PolicyTask(recordings, TINY, stage="pretrain", fraction=0.1).dataset()
    assert annotations(scarce) == ["full", "full", "full", "no_text"]  # one episode per task: ceil keeps it
    video = PolicyTask(recordings, TINY, stage="video").dataset()  # every episode, the hand video too
    assert annotations(video) == ["full", "full", "full", "no_action", "no_text"]
    with pytest.raises(ValueError, match="unknown policy training stage"):
        PolicyTask(recordings, TINY, stage="play")


def test_collate_embeds_text_and_nulls_the_empty_instruction(recordings: Path) -> None:
    task = PolicyTask(recordings, TINY, stage="pretrain")
    ds = task.dataset()
    samples = [ds[i] for i in range(len(ds))]
    batch = task.collate(samples)
    empty = np.array([s["instruction"] == "" for s in samples])
    assert empty.any() and not empty.all()
    assert batch["has_text"].numpy().tolist() == (~empty).tolist()
    assert (batch["text"][torch.from_numpy(empty)] == 0).all()
    i = int(np.flatnonzero(~empty)[0])
    expected = get_text_encoder("cpu").encode([samples[i]["instruction"]]).pooled[0]
    assert torch.allclose(batch["text"][i], expected)


def test_tiny_model_overfits_a_handful_of_windows(recordings: Path, one_thread) -> None:
    history = fit_batch(TINY, handful(PolicyTask(recordings, TINY, stage="pretrain")), steps=150)
    first, last = history[0], history[-1]
    assert last["total"] < first["total"] / 5
    assert last["arm"] < first["arm"] / 20 and last["gripper"] < first["gripper"] / 5
    assert last["future_static"] < first["future_static"] / 2


def _train(recordings: Path, out: Path, *extra: str) -> Path:
    args = ["train", "policy", "--data", str(recordings), "--out", str(out), "--config", "tiny"]
    assert cli_main([*args, "--steps", "6", "--batch-size", "4", "--ckpt-every", "3", "--quiet", *extra]) == 0
    return out / "checkpoints" / "step_00000006"


def test_train_checkpoint_act_round_trip(recordings: Path, tmp_path: Path, one_thread) -> None:
    ckpt = _train(recordings, tmp_path / "pre")
    assert (ckpt / "config.json").is_file() and (ckpt / "model.safetensors").is_file()
    policy = Policy.load(ckpt)
    assert policy.config == TINY
    config, weights = load_checkpoint(ckpt)
    assert config["task"] == "policy" and all(torch.equal(policy.model.state_dict()[k], v) for k, v in weights.items())
    _, older = load_checkpoint(tmp_path / "pre" / "checkpoints" / "step_00000003")
    from_run = Policy.load(tmp_path / "pre").model.state_dict()  # a run folder: its newest checkpoint
    assert all(torch.equal(from_run[k], v) for k, v in weights.items())
    assert any(not torch.equal(from_run[k], v) for k, v in older.items())
    other = save_model_checkpoint(tmp_path / "gen", {"size": 1}, {"w": torch.zeros(1)}, task="goalgen", step=1)
    with pytest.raises(ValueError, match=rf"{other}: a 'goalgen' checkpoint, not a policy one"):
        Policy.load(other)
    with pytest.raises(FileNotFoundError, match="no checkpoint at"):
        Policy.load(tmp_path / "nothing-here")

    # The T < h path: act on the first T frames of a window equals step T-1 of a full forward.
    sample = PolicyDataset.from_folder(recordings, config=data_config(TINY))[0]
    hwc = lambda x: np.ascontiguousarray(x.transpose(0, 2, 3, 1))  # noqa: E731
    static, wrist, goal = hwc(sample["static"]), hwc(sample["wrist"]), hwc(sample["goal"][None])[0]
    text, has_text = policy._text_input(sample["instruction"])
    as_batch = lambda x: torch.from_numpy(np.asarray(x))[None]  # noqa: E731
    with torch.no_grad():
        full = policy.model(
            as_batch(sample["static"]), as_batch(sample["wrist"]), as_batch(sample["states"]),
            as_batch(sample["goal"]), text, has_text,
        )  # fmt: skip
    for t in range(1, TINY.history + 1):
        chunk, progress = policy.act(static[:t], wrist[:t], sample["states"][:t], sample["instruction"], goal)
        expected = to_env_actions(full.arm[0, t - 1], full.gripper_logit[0, t - 1], TINY).numpy()
        assert chunk.shape == (TINY.chunk, 7) and np.allclose(chunk, expected, atol=1e-5)
        assert set(np.unique(chunk[:, 6])) <= {0.0, 1.0}
        assert progress == pytest.approx(float(full.progress[0, t - 1]), abs=1e-6)
    # The images may come at the recorded size; act resizes them to the model's.
    big = lambda x: np.repeat(np.repeat(x, 2, -2), 2, -3)  # noqa: E731
    assert policy.act(big(static), big(wrist), sample["states"], "", big(goal))[0].shape == (TINY.chunk, 7)
    with pytest.raises(ValueError, match="1 <= T <= 3"):
        policy.act(np.concatenate([static, static]), wrist, np.zeros((6, 15)), "", goal)
    with pytest.raises(ValueError, match="uint8"):
        policy.act(static.astype(np.float32), wrist, sample["states"], "", goal)
    with pytest.raises(ValueError, match="one length"):
        policy.act(static[:2], wrist, sample["states"], "", goal)

    # Finetuning from it starts from exactly its weights.
    task = PolicyTask(recordings, TINY, stage="finetune", init=tmp_path / "pre")
    start = task.build_model().state_dict()
    assert all(torch.equal(start[k], v) for k, v in weights.items())
    finetuned = Policy.load(_train(recordings, tmp_path / "fine", "--stage", "finetune", "--init", str(ckpt)))
    assert any(not torch.equal(finetuned.model.state_dict()[k], v) for k, v in weights.items())
    with pytest.raises(SystemExit, match="do not fit"):
        _train(recordings, tmp_path / "bad", "--stage", "finetune", "--init", str(ckpt), "--config", "cpu")


def test_no_text_policy_ignores_the_instruction(recordings: Path, tmp_path: Path, one_thread) -> None:
    policy = Policy.load(_train(recordings, tmp_path / "notext", "--no-text"))
    assert not policy.config.use_text
    sample = Subset(PolicyDataset.from_folder(recordings, config=data_config(TINY)), [0])[0]
    hwc = lambda x: np.ascontiguousarray(x.transpose(0, 2, 3, 1))  # noqa: E731
    obs = (hwc(sample["static"]), hwc(sample["wrist"]), sample["states"])
    goal = hwc(sample["goal"][None])[0]
    a = policy.act(*obs, "open the drawer", goal)
    b = policy.act(*obs, "turn on the light", goal)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert not np.array_equal(a[0], policy.act(*obs, "open the drawer", 255 - goal)[0])  # the goal does count


def test_resume_repeats_the_interrupted_run(recordings: Path, tmp_path: Path, one_thread) -> None:
    """The policy's randomness (cVAE noise, goal offsets) follows the trainer's seeding, so continuing
    from the step-3 checkpoint reproduces step 6 exactly."""
    final = _train(recordings, tmp_path / "run")
    _, uninterrupted = load_checkpoint(final)
    shutil.rmtree(final)  # as if the process died between the checkpoints at steps 3 and 6
    _, resumed = load_checkpoint(_train(recordings, tmp_path / "run", "--resume"))
    assert all(torch.equal(resumed[k], v) for k, v in uninterrupted.items())
