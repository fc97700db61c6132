"""The policy under DistributedDataParallel: two gloo processes (torchrun) train the tiny policy on
real recordings and end with the weights one process ends with on the same global batches.

Two things make that hold (and without them the weights differed by up to 5e-3 after 6 steps, i.e.
by most of Adam's 6 x lr of movement): every sample carries its own cVAE noise (drawn from its stream
position, not from the rank's generator), and the masked means divide by the ranks' mean count
(``count_mean``), so DDP's averaged gradient is the global batch's.

The tolerance, 1e-6 (a thousandth of one Adam step at lr 1e-3; observed: about 1e-7), covers the
different float summation order of two half batches plus an all-reduce versus one batch. The one
exception is the attention *key* biases: softmax ignores a constant added to a row's logits, so
their true gradient is exactly zero and what they receive is rounding noise, which Adam rescales to
steps of order lr whatever its size. They are compared against that bound, steps x lr, instead.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import torch
from _train_worker import policy_run
from safetensors.torch import load_file

from grmg.checkpoint import load_checkpoint
from grmg.generation import GenerateConfig, generate
from grmg.train import Trainer

ROOT = Path(__file__).parents[1]
WORKER = Path(__file__).parent / "_train_worker.py"
STEPS, ATOL = 6, 1e-6


def key_bias_split(name: str, value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
    """(entries compared at ATOL, attention key biases or None): ``kv.bias`` is [key bias; value bias]."""
    if name.endswith("attn.kv.bias"):
        keys, values = value.chunk(2)
        return values, keys
    return value, None


def test_two_gloo_processes_match_one(tmp_path: Path) -> None:
    data = tmp_path / "recordings"
    generate(GenerateConfig(out=data, episodes=2, tasks=("open_drawer", "turn_on_light"), image_size=16))
    generate(GenerateConfig(out=data, episodes=1, tasks=("close_drawer",), annotation="no_text", image_size=16, seed=3))
    weights = tmp_path / "weights"
    weights.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    launcher = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    args = [str(WORKER), str(tmp_path / "ddp"), "--steps", str(STEPS), "--policy-data", str(data)]
    proc = subprocess.run([*launcher, *args, "--weights-dir", str(weights)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=240)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    rank0, rank1 = (load_file(str(weights / f"rank{r}.safetensors")) for r in (0, 1))
    assert rank0.keys() == rank1.keys() and all(torch.equal(rank0[k], rank1[k]) for k in rank0)  # one replica
    config, ema = load_checkpoint(tmp_path / "ddp")
    assert config["task"] == "policy" and config["step"] == STEPS
    assert all(torch.equal(ema[k], rank0[f"ema.{k}"]) for k in ema)

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        task, train = policy_run(data, STEPS)
        single = Trainer(task, train, tmp_path / "one", progress=False).fit().model.state_dict()
    finally:
        torch.set_num_threads(before)
    assert single.keys() == {k[4:] for k in rank0 if k.startswith("raw.")}
    for name, value in single.items():
        exact, keys = key_bias_split(name, rank0[f"raw.{name}"] - value)
        torch.testing.assert_close(exact, torch.zeros_like(exact), atol=ATOL, rtol=0, msg=lambda m, n=name: f"{n}: {m}")
        if keys is not None:
            assert keys.abs().max() <= STEPS * train.lr, name
