"""Damaged weight files: every checkpoint records the sha256 of its weight files, every load checks
it and names the file in a one-line error, and `--resume` falls back to the newest intact checkpoint."""

import json
import os
import shutil
import struct
from pathlib import Path

import pytest
import torch
from _train_worker import toy_config

from grmg.checkpoint import (
    CHECKSUMS,
    CorruptCheckpoint,
    export_checkpoint,
    file_digest,
    load_checkpoint,
    save_model_checkpoint,
    step_dir,
)
from grmg.cli import main
from grmg.goalgen import GoalGenerator
from grmg.goalgen import get_config as goalgen_config
from grmg.goalgen.model import GoalDiffusion
from grmg.policy import Policy
from grmg.policy import get_config as policy_config
from grmg.policy.model import PolicyModel
from grmg.train import Trainer
from grmg.train.toy import ToyRegression


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 100])


def random_bytes(path: Path) -> None:
    path.write_bytes(os.urandom(path.stat().st_size))


def flip_one_bit(path: Path) -> None:
    """Flip the lowest bit of one byte in the middle of the tensor data (past the JSON header)."""
    data = bytearray(path.read_bytes())
    data_start = 8 + struct.unpack("<Q", data[:8])[0]
    at = (data_start + len(data)) // 2
    data[at] ^= 1
    path.write_bytes(bytes(data))


DAMAGE = {"truncated": truncate, "random": random_bytes, "bit flip": flip_one_bit}


def tiny_checkpoint(folder: Path) -> Path:
    return save_model_checkpoint(folder, {"width": 3}, {"w": torch.randn(64, 64)}, task="unit")


@pytest.mark.parametrize("damage", DAMAGE)
def test_damaged_weights_are_refused_naming_the_file(tmp_path: Path, damage: str) -> None:
    path = tiny_checkpoint(tmp_path / "ckpt")
    weights = path / "model.safetensors"
    recorded = json.loads((path / "config.json").read_text())[CHECKSUMS]
    assert recorded == {"model.safetensors": {"sha256": file_digest(weights), "bytes": weights.stat().st_size}}
    load_checkpoint(path)  # intact: loads
    DAMAGE[damage](weights)
    with pytest.raises(CorruptCheckpoint) as caught:
        load_checkpoint(path)
    message = str(caught.value)
    assert message.startswith(f"{weights}: corrupt weights") and "\n" not in message


def test_a_checkpoint_without_checksums_still_loads_and_a_garbled_one_is_named(tmp_path: Path) -> None:
    """Checkpoints written before checksums (the shipped ones): loaded unchecked, so a bit flip in the
    tensor data goes unnoticed, but a truncated file still fails with its name, through safetensors."""
    path = tiny_checkpoint(tmp_path / "ckpt")
    config = json.loads((path / "config.json").read_text())
    del config[CHECKSUMS]
    (path / "config.json").write_text(json.dumps(config))
    weights = path / "model.safetensors"
    flip_one_bit(weights)
    assert load_checkpoint(path)[1]["w"].shape == (64, 64)
    truncate(weights)
    with pytest.raises(CorruptCheckpoint, match=r"model\.safetensors: not a readable safetensors file") as caught:
        load_checkpoint(path)
    assert str(caught.value).startswith(str(weights)) and "\n" not in str(caught.value)


def test_export_records_the_checksums_of_its_own_files(tmp_path: Path) -> None:
    src = tiny_checkpoint(tmp_path / "src")
    dst = export_checkpoint(src, tmp_path / "half")  # float16: other bytes than the source's
    recorded = json.loads((dst / "config.json").read_text())[CHECKSUMS]
    assert recorded["model.safetensors"]["sha256"] == file_digest(dst / "model.safetensors")
    assert load_checkpoint(dst)[1]["w"].dtype == torch.float16


@pytest.mark.parametrize("damage", DAMAGE)
def test_policy_and_goal_generator_loads_name_the_damaged_file(tmp_path: Path, damage: str) -> None:
    pc, gc = policy_config("tiny"), goalgen_config("tiny")
    policy = save_model_checkpoint(tmp_path / "policy", pc.to_json(), PolicyModel(pc).state_dict(), task="policy")
    goalgen = save_model_checkpoint(tmp_path / "goalgen", gc.to_json(), GoalDiffusion(gc).state_dict(), task="goalgen")
    for folder in (policy, goalgen):
        DAMAGE[damage](folder / "model.safetensors")
    with pytest.raises(CorruptCheckpoint, match=f"^{policy / 'model.safetensors'}: corrupt weights"):
        Policy.load(policy)
    with pytest.raises(CorruptCheckpoint, match=f"^{goalgen / 'model.safetensors'}: corrupt weights"):
        GoalGenerator.from_checkpoint(goalgen, device="cpu")
    with pytest.raises(SystemExit) as caught:  # the command line: one line, no traceback
        main(["rollout", "--policy", str(policy), "--goalgen", str(goalgen), "--task", "open_drawer", "--save",
              str(tmp_path / "r.rrd")])  # fmt: skip
    assert str(caught.value).startswith(f"grmg rollout: {policy / 'model.safetensors'}: corrupt weights")
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(
    ("damaged", "damage"),
    [
        ("model.safetensors", "bit flip"),
        ("train_state/model_raw.safetensors", "truncated"),
        ("train_state/state.safetensors", "random"),
        ("train_state/state.json", "truncated"),  # not a weight file, but damage all the same
    ],
)
def test_resume_skips_a_corrupt_newest_checkpoint(tmp_path: Path, capsys, damaged: str, damage: str) -> None:
    run = tmp_path / "run"
    reference = Trainer(ToyRegression(), toy_config(steps=15, keep_checkpoints=3), run, progress=False).fit()
    shutil.rmtree(step_dir(run, 15))  # as if killed before step 15, with step 10's checkpoint then damaged
    newest = step_dir(run, 10)
    DAMAGE[damage](newest / damaged)
    capsys.readouterr()
    resumed = Trainer(ToyRegression(), toy_config(steps=15, keep_checkpoints=3), run, progress=False).fit(resume=True)
    out, err = capsys.readouterr()
    assert f"resume: skipping {newest / damaged}: " in err and "unusable" in err
    assert f"continuing {step_dir(run, 5)} at step 5" in out
    assert resumed.step == 15
    for name, value in reference.model.state_dict().items():  # steps 6-15 retrained exactly
        torch.testing.assert_close(resumed.model.state_dict()[name], value, atol=1e-6, rtol=0)
    unusable = run / "checkpoints" / "unusable" / "step_00000010"
    assert (unusable / damaged).is_file()  # set aside, not deleted
    kept = ["step_00000005", "step_00000010", "step_00000015", "unusable"]
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == kept
    load_checkpoint(step_dir(run, 10))  # the retrained step 10 replaced it and is intact


def test_checkpoints_set_aside_are_bounded_by_keep_checkpoints(tmp_path: Path) -> None:
    run = tmp_path / "run"
    config = toy_config(steps=20, keep_checkpoints=2)
    Trainer(ToyRegression(), config, run, progress=False).fit()
    aside = run / "checkpoints" / "unusable"
    for step in (20, 15, 10):  # three resumes, each finding the newest checkpoint damaged
        for gone in range(step + 5, 21, 5):
            shutil.rmtree(step_dir(run, gone), ignore_errors=True)
        flip_one_bit(step_dir(run, step) / "model.safetensors")
        Trainer(ToyRegression(), toy_config(steps=step, keep_checkpoints=2), run, progress=False).fit(resume=True)
    assert sorted(p.name for p in aside.iterdir()) == ["step_00000010", "step_00000015"]  # the latest two set aside


def test_resume_with_no_intact_checkpoint_starts_over(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    Trainer(ToyRegression(), toy_config(steps=5), run, progress=False).fit()
    flip_one_bit(step_dir(run, 5) / "model.safetensors")
    resumed = Trainer(ToyRegression(), toy_config(steps=5), run, progress=False).fit(resume=True)
    out, err = capsys.readouterr()
    assert "resume: skipping" in err and "starting at step 0" in out
    logged = [json.loads(line)["step"] for line in (run / "log.jsonl").read_text().splitlines()]
    assert resumed.step == 5 and logged == [1, 2, 3, 4, 5]
