"""The shared training machinery on a real toy task: schedule, clipping, EMA, pickle-free checkpoints,
atomic writes, data order, a resumed run after SIGKILL, SIGTERM or Ctrl+C matching an uninterrupted
one, and DDP."""

import json
import os
import pickle
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from _train_worker import ENDLESS_STEPS, ENDLESS_TOY, SignalledMidStep, toy_config, wait_until_logged
from safetensors.torch import load_file
from torch import nn

from grmg.checkpoint import latest_checkpoint, load_checkpoint, save_model_checkpoint, step_dir
from grmg.commands.fit import fit_or_exit
from grmg.train import EMA, TrainConfig, Trainer
from grmg.train.launch import main as launch_main
from grmg.train.sampler import DataOrder, PositionDataset, StepBatchSampler
from grmg.train.schedule import lr_multiplier, make_scheduler
from grmg.train.stop import TrainingStopped
from grmg.train.toy import ToyDataset, ToyRegression
from grmg.train.trainer import make_optimizer, train_step
from grmg.train.tree import load_tree, save_tree

ROOT = Path(__file__).parents[1]
WORKER = Path(__file__).parent / "_train_worker.py"


@pytest.fixture
def no_unpickling(monkeypatch):
    """Loading must never unpickle: make every route to it raise."""

    def refuse(*args, **kwargs):
        raise AssertionError("checkpoint loading called an unpickler")

    monkeypatch.setattr(torch, "load", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)


def run_worker(*args: str, torchrun: bool = False) -> subprocess.CompletedProcess:
    launcher = ["-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"] if torchrun else []
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, *launcher, str(WORKER), *args]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=180)


def assert_same_weights(a: dict, b: dict, atol: float = 0.0) -> None:
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], atol=atol, rtol=0, msg=lambda m, k=k: f"{k}: {m}")


def test_warmup_then_cosine_to_floor():
    f = [lr_multiplier(s, warmup_steps=10, total_steps=110, min_ratio=0.1) for s in (0, 4, 9, 10, 60, 110, 500)]
    assert f == pytest.approx([0.1, 0.5, 1.0, 1.0, 0.55, 0.1, 0.1])
    model = nn.Linear(3, 3)
    config = TrainConfig(steps=110, warmup_steps=10, lr=2e-3, min_lr_ratio=0.1)
    optimizer = make_optimizer(model, config, torch.device("cpu"))
    scheduler = make_scheduler(optimizer, config)
    used = []
    for _ in range(110):
        used.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert used[0] == pytest.approx(2e-4) and used[9] == pytest.approx(2e-3) and used[60] == pytest.approx(1.1e-3)
    assert all(g["lr"] == pytest.approx(2e-4) for g in optimizer.param_groups)  # floor reached after the last step
    decays = [g["weight_decay"] for g in optimizer.param_groups]
    assert decays == [config.weight_decay, 0.0]  # the weight matrix decays, the bias does not


def _one_step(grad_clip):
    torch.manual_seed(0)
    task = ToyRegression(dropout=0.0)
    model = task.build_model()
    config = TrainConfig(steps=10, grad_clip=grad_clip)
    optimizer = make_optimizer(model, config, torch.device("cpu"))
    batch = task.collate([task.dataset()[i] for i in range(8)])
    batch["y"] = batch["y"] * 1000  # a loss whose gradient norm is far above 1
    out = train_step(model, task, batch, optimizer, make_scheduler(optimizer, config), EMA(model), grad_clip)
    applied = torch.nn.utils.get_total_norm([p.grad for p in model.parameters()])
    return out, applied


def test_gradient_clipping_is_applied():
    out, applied = _one_step(grad_clip=1.0)
    assert out.grad_norm > 100  # the logged norm is the one before clipping
    assert applied == pytest.approx(1.0, rel=1e-5)
    out, applied = _one_step(grad_clip=None)
    assert applied == pytest.approx(out.grad_norm.item(), rel=1e-6) and applied > 100


def test_ema_update_formula_and_buffers():
    model = nn.Sequential(nn.Linear(2, 2), nn.BatchNorm1d(2))
    ema = EMA(model, decay=0.999, warmup=True)
    before = [p.detach().clone() for p in ema.model.parameters()]
    with torch.no_grad():
        for p in model.parameters():
            p.add_(1.0)
        model[1].running_mean.fill_(3.0)
    ema.update(model)  # first update: decay min(0.999, 1/10) = 0.1
    for old, new, p in zip(before, ema.model.parameters(), model.parameters(), strict=True):
        torch.testing.assert_close(new, 0.1 * old + 0.9 * p.detach())
    assert torch.equal(ema.model[1].running_mean, torch.full((2,), 3.0))
    assert ema.current_decay() == pytest.approx(2 / 11)
    flat = EMA(model, decay=0.999, warmup=False)
    start = [p.detach().clone() for p in flat.model.parameters()]
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(-2.0)
    flat.update(model)
    for old, new, p in zip(start, flat.model.parameters(), model.parameters(), strict=True):
        torch.testing.assert_close(new, 0.999 * old + 0.001 * p.detach())
    assert not any(p.requires_grad for p in ema.model.parameters()) and not ema.model.training


def test_optimizer_state_round_trip_is_bit_exact(tmp_path, no_unpickling):
    torch.manual_seed(0)
    model = ToyRegression().build_model()
    config = TrainConfig(steps=10, lr=1e-2)
    optimizer = make_optimizer(model, config, torch.device("cpu"))
    x, y = torch.randn(16, 8), torch.randn(16, 2)
    for _ in range(3):
        optimizer.zero_grad()
        nn.functional.mse_loss(model(x), y).backward()
        optimizer.step()
    state = {"optimizer": optimizer.state_dict(), "pair": (1, 2.5), "none": None, "ints": {3: "x", 7: [0.1]}}
    save_tree(tmp_path, "state", state)
    back = load_tree(tmp_path, "state")
    assert back["pair"] == (1, 2.5) and back["none"] is None and back["ints"] == {3: "x", 7: [0.1]}
    assert back["optimizer"]["param_groups"] == state["optimizer"]["param_groups"]
    assert back["optimizer"]["state"].keys() == state["optimizer"]["state"].keys()  # integer parameter ids
    for pid, entry in state["optimizer"]["state"].items():
        for name, value in entry.items():
            assert (
                torch.equal(back["optimizer"]["state"][pid][name], value)
                and back["optimizer"]["state"][pid][name].dtype == value.dtype
            )
    with pytest.raises(TypeError, match="without pickle"):
        save_tree(tmp_path, "bad", {"fn": object()})


def test_checkpoint_round_trip_without_pickle(tmp_path, no_unpickling):
    shared = torch.randn(4, 3)
    state = {
        "w": torch.randn(3, 5).t(),  # not contiguous
        "tied_a": shared,
        "tied_b": shared,  # the same storage twice, as tied embeddings are
        "half": torch.randn(7).to(torch.bfloat16),
        "count": torch.tensor(5, dtype=torch.int64),
    }
    path = save_model_checkpoint(tmp_path / "ckpt", {"width": 3, "name": "x"}, state, task="unit", step=12)
    assert sorted(p.name for p in path.iterdir()) == ["config.json", "model.safetensors"]
    config, loaded = load_checkpoint(path)
    assert config["model"] == {"width": 3, "name": "x"} and config["step"] == 12 and config["task"] == "unit"
    for k, v in state.items():
        assert torch.equal(loaded[k], v) and loaded[k].dtype == v.dtype
    save_model_checkpoint(path, {"width": 4}, {"w": torch.ones(1)}, task="unit")  # replacing one in place
    assert load_checkpoint(path)[0]["model"] == {"width": 4}
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]
    with pytest.raises(FileNotFoundError, match="only training checkpoints"):
        load_checkpoint(path, raw=True)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load_checkpoint(tmp_path / "nothing")


def test_failed_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    run = tmp_path / "run"
    Trainer(ToyRegression(), toy_config(steps=5), run, progress=False).fit()

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("grmg.train.tree.save_file", crash)  # dies while writing train_state/state.*
    with pytest.raises(OSError, match="disk full"):
        Trainer(ToyRegression(), toy_config(steps=10), run, progress=False).fit(resume=True)
    assert latest_checkpoint(run, training=True) == step_dir(run, 5)
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["step_00000005"]


def test_data_order_is_a_function_of_seed_and_step():
    order = DataOrder(10, seed=3)
    epochs = [[order.index(p) for p in range(e * 10, (e + 1) * 10)] for e in range(3)]
    assert all(sorted(e) == list(range(10)) for e in epochs) and epochs[0] != epochs[1]
    assert [DataOrder(10, seed=3).index(p) for p in range(25, 30)] == [order.index(p) for p in range(25, 30)]
    assert [DataOrder(10, seed=4).index(p) for p in range(10)] != epochs[0]
    full = list(StepBatchSampler(8, 0, 6))
    ranks = [list(StepBatchSampler(8, 0, 6, rank=r, world_size=2)) for r in (0, 1)]
    assert all(a + b == g for a, b, g in zip(*ranks, full, strict=True))  # the ranks split each global batch
    assert list(StepBatchSampler(8, 4, 6)) == full[4:]  # resuming at step 4 continues the same stream
    with pytest.raises(ValueError, match="not divisible"):
        StepBatchSampler(9, 0, 6, world_size=2)
    data = PositionDataset(ToyDataset(), seed=3)
    assert torch.equal(data[13]["x"], data[13]["x"])  # the item's noise is fixed by its position
    assert not torch.equal(data[13]["x"], data[13 + 64]["x"])  # the same sample in another epoch gets new noise


def test_resume_after_sigkill_matches_an_uninterrupted_run(tmp_path, no_unpickling, capsys):
    reference = Trainer(ToyRegression(), toy_config(), tmp_path / "ref", progress=False).fit()
    run = tmp_path / "run"
    proc = run_worker(str(run), "--kill-at", "13")
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert latest_checkpoint(run, training=True) == step_dir(run, 10)
    assert [r["step"] for r in map(json.loads, (run / "log.jsonl").read_text().splitlines())][-1] == 12
    torn = run / "checkpoints" / ".tmp-step_00000015-4242"  # a writer killed mid-checkpoint leaves this
    (torn / "train_state").mkdir(parents=True)
    (torn / "config.json").write_text('{"format": "grmg-checkpoint", "ver')
    foreign = step_dir(run, 99)  # a step folder with files missing is skipped, not trusted
    foreign.mkdir()
    (foreign / "config.json").write_text((step_dir(run, 10) / "config.json").read_text())
    resumed = Trainer(ToyRegression(), toy_config(), run, progress=False).fit(resume=True)
    assert f"resume: skipping {foreign}: missing" in capsys.readouterr().err
    assert resumed.step == 20 and not torn.exists()
    assert_same_weights(resumed.model.state_dict(), reference.model.state_dict(), atol=1e-6)
    assert_same_weights(resumed.ema_model.state_dict(), reference.ema_model.state_dict(), atol=1e-6)
    ref_log = [json.loads(line) for line in (tmp_path / "ref" / "log.jsonl").read_text().splitlines()]
    run_log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in run_log] == list(range(1, 21))  # the killed run's steps 11-12 were replaced
    for a, b in zip(ref_log, run_log, strict=True):
        assert a["loss"] == pytest.approx(b["loss"], abs=1e-6) and a["lr"] == pytest.approx(b["lr"])
    losses = [r["loss"] for r in ref_log]
    assert sum(losses[-5:]) < 0.7 * sum(losses[:5])  # it does learn (per-step losses of 8 samples are noisy)
    final = step_dir(run, 20)
    assert_same_weights(load_file(str(final / "model.safetensors")), reference.ema_model.state_dict(), atol=1e-6)
    resumed_opt = load_tree(final / "train_state", "state")["optimizer"]["state"]
    reference_opt = load_tree(step_dir(tmp_path / "ref", 20) / "train_state", "state")["optimizer"]["state"]
    for pid in reference_opt:
        assert_same_weights(resumed_opt[pid], reference_opt[pid], atol=1e-6)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_checkpoints_the_step_it_came_in_and_resume_matches(tmp_path, no_unpickling, signum):
    reference = Trainer(ToyRegression(), toy_config(), tmp_path / "ref", progress=False).fit()
    run, handlers = tmp_path / "run", {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises(TrainingStopped) as stopped:
        twice = (signum,) * (2 if signum == signal.SIGTERM else 1)  # a second SIGTERM changes nothing
        Trainer(SignalledMidStep(13, *twice), toy_config(), run, progress=False).fit()
    assert {s: signal.getsignal(s) for s in handlers} == handlers  # the loop's handlers are gone
    e = stopped.value
    assert (e.step, e.checkpoint, e.exit_code) == (13, step_dir(run, 13), 128 + signum)  # not step 10's
    assert f"stopped by {signal.Signals(signum).name} at step 13 of 20" in str(e)
    if signum == signal.SIGINT:  # a second Ctrl+C quits at once: here it came mid-step, before any save
        run = tmp_path / "twice"
        with pytest.raises(KeyboardInterrupt, match="second Ctrl"):
            Trainer(SignalledMidStep(13, signum, signum), toy_config(), run, progress=False).fit()
        assert latest_checkpoint(run, training=True) == step_dir(run, 10)
    resumed = Trainer(ToyRegression(), toy_config(), run, progress=False).fit(resume=True)
    assert resumed.step == 20
    assert_same_weights(resumed.model.state_dict(), reference.model.state_dict(), atol=1e-6)
    assert_same_weights(resumed.ema_model.state_dict(), reference.ema_model.state_dict(), atol=1e-6)
    last = Trainer(SignalledMidStep(20, signum), toy_config(), tmp_path / "last", progress=False).fit()
    assert last.step == 20  # a stop asked for in the last step: the run is done, not stopped


def test_a_stopped_grmg_train_exits_with_the_signal_s_code_and_says_how_to_go_on(tmp_path, capsys):
    run = tmp_path / "run"
    with pytest.raises(SystemExit) as exited:
        fit_or_exit("grmg train toy", SignalledMidStep(7, signal.SIGTERM), toy_config(), run, False, True)
    assert exited.value.code == 143
    err = capsys.readouterr().err
    assert f"grmg train toy: stopped by SIGTERM at step 7 of 20; checkpoint {step_dir(run, 7)}; the same " in err
    assert err.rstrip().endswith("with --resume continues from it")


def test_sigterm_from_outside_stops_a_launched_run_with_its_exit_code(tmp_path):
    """The command-line path: a run far from done, signalled by another process once it has logged a
    step, exits 143 and names the checkpoint of the step it stopped at, whichever step that is."""
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "grmg.train.launch", *ENDLESS_TOY, "--out", str(run)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    wait_until_logged(run, lambda: proc.poll() is None)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    stopped_at = int(latest_checkpoint(run, training=True).name.removeprefix("step_"))
    assert f"stopped by SIGTERM at step {stopped_at} of {ENDLESS_STEPS}; checkpoint {step_dir(run, stopped_at)}" in err
    assert stopped_at >= 1


def test_ddp_two_processes_on_gloo_match_one_process(tmp_path, no_unpickling):
    run, weights = tmp_path / "ddp", tmp_path / "weights"
    weights.mkdir()
    proc = run_worker(str(run), "--steps", "12", "--ckpt-every", "6", "--dropout", "0", "--weights-dir", str(weights),
                      torchrun=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    rank0, rank1 = (load_file(str(weights / f"rank{r}.safetensors")) for r in (0, 1))
    assert_same_weights(rank0, rank1)  # bit-identical replicas
    config, ema = load_checkpoint(run)
    assert config["step"] == 12 and config["train"]["batch_size"] == 8
    assert load_tree(step_dir(run, 12) / "train_state", "state")["world_size"] == 2
    assert_same_weights(ema, {k[4:]: v for k, v in rank0.items() if k.startswith("ema.")})
    single = Trainer(ToyRegression(dropout=0.0), toy_config(steps=12, ckpt_every=6), tmp_path / "one", progress=False)
    result = single.fit()
    raw = {k[4:]: v for k, v in rank0.items() if k.startswith("raw.")}
    assert_same_weights(raw, result.model.state_dict(), atol=1e-6)  # 2 x 4 samples/rank == 8 samples in one
    assert len((run / "log.jsonl").read_text().splitlines()) == 12  # one writer: rank 0


def test_worker_processes_load_the_same_batches(tmp_path):
    """Items drawn in DataLoader workers get the same per-position noise as in the main process."""
    main = Trainer(ToyRegression(), toy_config(steps=6), tmp_path / "main", progress=False).fit()
    workers = Trainer(ToyRegression(), toy_config(steps=6, num_workers=2), tmp_path / "workers", progress=False).fit()
    assert_same_weights(main.model.state_dict(), workers.model.state_dict())


def test_resume_refuses_a_different_run(tmp_path):
    run = tmp_path / "run"
    Trainer(ToyRegression(), toy_config(steps=5), run, progress=False).fit()
    with pytest.raises(FileExistsError, match="--resume"):
        Trainer(ToyRegression(), toy_config(steps=5), run, progress=False).fit()
    with pytest.raises(ValueError, match=r"lr: 0\.01 -> 0\.02"):
        Trainer(ToyRegression(), toy_config(steps=8, lr=2e-2), run, progress=False).fit(resume=True)
    with pytest.raises(ValueError, match="dataset of 64 samples, this one has 32"):
        Trainer(ToyRegression(size=32), toy_config(steps=8), run, progress=False).fit(resume=True)
    longer = Trainer(ToyRegression(), toy_config(steps=8, log_every=4), run, progress=False).fit(resume=True)
    assert longer.step == 8  # steps and logging may change on resume
    with pytest.raises(ValueError, match="batch_size must be at least 1"):
        TrainConfig(batch_size=0)
    with pytest.raises(ValueError, match=r"unknown TrainConfig field\(s\) \['speed'\]"):
        TrainConfig.from_json({"speed": 1})


def test_sample_hook_gets_the_ema_model_and_the_log_has_every_field(tmp_path):
    run = tmp_path / "run"
    Trainer(ToyRegression(), toy_config(steps=6, log_every=2, sample_every=3, ckpt_every=6), run, progress=False).fit()
    samples = sorted((run / "samples").iterdir())
    assert [p.name for p in samples] == ["step_00000003.json", "step_00000006.json"]
    assert all(json.loads(p.read_text())["training"] is False for p in samples)
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [2, 4, 6]
    assert all({"loss", "lr", "samples_per_s", "grad_norm", "mae"} <= r.keys() and r["samples_per_s"] > 0 for r in log)


def test_launch_entry_point(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["grmg.train.toy:ToyRegression", "--out", str(out), "--steps", "4", "--batch-size", "4", "--quiet"]
    assert launch_main([*args, "--grad-clip", "none", "--precision", "bf16", "--task-kwargs", '{"hidden": 16}']) == 0
    config, state = load_checkpoint(out)
    assert config["train"]["grad_clip"] is None and config["train"]["precision"] == "bf16"
    assert config["model"]["hidden"] == 16 and state["0.weight"].shape == (16, 8)
    assert "trained toy to step 4" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="module:callable"):
        launch_main(["grmg.train.toy", "--out", str(out)])
