"""The checkpoints shipped in grmg/pretrained: present, pickle-free, and used when none is given.

A fresh install must run the GR-MG agent without training, so these load the committed files
themselves (never a stand-in), with torch's pickle loader made to fail.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from _tiny_agent import rrd_rows

from grmg.checkpoint import export_checkpoint, load_checkpoint
from grmg.cli import main
from grmg.goalgen import GoalGenerator
from grmg.policy import Policy
from grmg.policy.backbone import weights_path
from grmg.pretrained import ROOT, pretrained_dir, resolve
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.viz.sinks import verify_rrd

SHIPPED_MB = 30  # the shipped checkpoints stay a few tens of MB at most: they are part of the package


@pytest.fixture(autouse=True)
def no_pickle(monkeypatch: pytest.MonkeyPatch) -> None:
    """torch.load is refused except for the one state dict a package ships, the frozen backbone's
    ImageNet weights, and that only with weights_only=True (no pickled code can run)."""
    real = torch.load

    def guarded(f, *a, **k):
        if Path(f) == weights_path() and k.get("weights_only") is True:
            return real(f, *a, **k)
        raise AssertionError(f"{f} was loaded through torch.load (pickle)")

    monkeypatch.setattr(torch, "load", guarded)


def test_shipped_checkpoints_are_small_float16_safetensors_with_a_model_card() -> None:
    total = sum(p.stat().st_size for p in (ROOT / "default").rglob("*") if p.is_file())
    assert total < SHIPPED_MB * 2**20, f"shipped checkpoints are {total / 2**20:.1f} MB"
    assert not list((ROOT / "default").rglob("*.pt")) and not list((ROOT / "default").rglob("train_state"))
    card = (ROOT / "default" / "MODEL_CARD.md").read_text()
    assert "grmg data generate" in card and "grmg train goalgen" in card and "grmg train policy" in card
    for kind in ("policy", "goalgen"):
        config, state = load_checkpoint(pretrained_dir("default", kind))
        assert config["task"] == kind and config["export"]["dtype"] == "float16"
        assert {t.dtype for t in state.values() if t.is_floating_point()} == {torch.float16}


def test_shipped_models_load_and_act() -> None:
    policy = Policy.load(pretrained_dir("default", "policy"))
    goalgen = GoalGenerator.from_checkpoint(pretrained_dir("default", "goalgen"))
    assert all(p.dtype == torch.float32 for p in policy.model.parameters())
    env = TabletopEnv(EnvConfig(variant="A", image_size=goalgen.config.image_size))
    obs = env.reset(seed=0)
    image = obs.images["static"]
    goal = goalgen.generate(image, "open the drawer", 0.0, seed=0)
    assert goal.shape == image.shape and goal.dtype == np.uint8
    # A trained "change" model keeps most of the scene: far closer to the current frame than noise is.
    assert np.abs(goal.astype(float) - image).mean() < 20
    with pytest.raises(ValueError, match="no shipped"):
        pretrained_dir("best", "policy")
    assert resolve("runs/x", "policy") == Path("runs/x") and resolve("default", "goalgen") == ROOT / "default/goalgen"


def test_rollout_without_checkpoints_uses_the_shipped_ones(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rollout.rrd"
    assert main(["rollout", "--task", "open_drawer", "--variant", "A", "--max-steps", "4", "--save", str(out)]) == 0
    printed = capsys.readouterr()
    assert "shipped default checkpoints" in printed.err and "goal images generated" in printed.out
    verify_rrd(out)
    assert len(rrd_rows(out, "/camera/static", "EncodedImage:blob")) == 4


def test_eval_json_without_checkpoints_prints_only_json_on_stdout(capsys) -> None:
    args = ["eval", "--agent", "grmg", "--variant", "A", "--chains", "1", "--max-steps", "2", "--json"]
    assert main(args) == 0
    printed = capsys.readouterr()
    summary = json.loads(printed.out)  # the notice went to stderr, so stdout pipes into a JSON reader
    assert summary["settings"]["agent"]["policy"] == "default" and "shipped default checkpoints" in printed.err
    assert main([*args, "--quiet"]) == 0
    printed = capsys.readouterr()
    assert json.loads(printed.out)["avg_len"] == summary["avg_len"]
    assert printed.err.strip().splitlines() == [
        "grmg eval: no --policy given; using the shipped default checkpoints (grmg/pretrained/default)"
    ]  # no bar


def test_export_casts_weights_and_drops_training_state(tmp_path: Path) -> None:
    src = pretrained_dir("default", "policy")
    dst = export_checkpoint(src, tmp_path / "p32", dtype=torch.float32, command="test")
    config, state = load_checkpoint(dst)
    _, original = load_checkpoint(src)
    assert config["export"] == {"from": src.name, "dtype": "float32", "command": "test"}  # no machine path
    assert all(torch.equal(state[k], original[k].float()) for k in original)
    assert sorted(p.name for p in dst.iterdir()) == ["config.json", "model.safetensors"]
    assert json.loads((dst / "config.json").read_text())["model"] == config["model"]
