"""The goal generator: prompts, dropout, guidance batching, learning, checkpoints, resume, CLI.

Real data throughout: a handful of scripted demonstrations written by `grmg data generate`'s
library call at 32 px, read back through the dataset, trained with the shared loop.
"""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import rerun.chunk
import torch

from grmg.cli import main
from grmg.datasets import GoalGenDataConfig, GoalGenDataset, Selection, is_held_out, select_episodes
from grmg.generation import GenerateConfig, generate
from grmg.goalgen import GoalGenerator, get_config
from grmg.goalgen.model import (
    GoalDiffusion,
    conditioning,
    diffusion_loss,
    dropout_masks,
    noise_scheduler,
    to_unit,
    widen_input,
)
from grmg.goalgen.sampling import GoalSampler, sampler_timesteps
from grmg.goalgen.train_task import GoalGenTask
from grmg.pretrained import pretrained_dir
from grmg.text import get_text_encoder
from grmg.train import TrainConfig, Trainer

TASKS = ("open_drawer", "close_drawer", "turn_on_light", "turn_off_light")


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("goalgen-data")
    generate(GenerateConfig(folder, episodes=4, tasks=TASKS, image_size=32))
    return folder


def tiny_train(steps: int, **overrides) -> TrainConfig:
    return TrainConfig(steps=steps, batch_size=4, lr=1e-3, warmup_steps=1, log_every=1, ckpt_every=2, **overrides)


def test_prompts_with_and_without_progress(data: Path) -> None:
    bins = torch.tensor([0, 7])
    task = GoalGenTask(data, get_config("tiny"))
    assert task.prompts(["open the drawer", "turn on the light"], bins) == [
        "open the drawer And 0% of the instruction has been completed.",
        "turn on the light And 70% of the instruction has been completed.",
    ]
    ablation = GoalGenTask(data, get_config("tiny", use_progress=False))
    assert ablation.prompts(["open the drawer", "turn on the light"], bins) == ["open the drawer", "turn on the light"]
    gen = GoalGenerator(GoalDiffusion(get_config("tiny")))
    expected = "close the drawer And 30% of the instruction has been completed."
    assert gen.prompts(["close the drawer"], [0.349]) == [expected]


def test_dropout_rates_match_instructpix2pix() -> None:
    cfg = get_config("tiny")
    drop_text, drop_image = dropout_masks(200_000, cfg, torch.Generator().manual_seed(0))
    text_only = (drop_text & ~drop_image).float().mean().item()
    image_only = (drop_image & ~drop_text).float().mean().item()
    both = (drop_text & drop_image).float().mean().item()
    for rate in (text_only, image_only, both):
        assert rate == pytest.approx(0.05, abs=0.003)


@pytest.mark.parametrize(
    ("guidance", "branches"),
    [((7.5, 2.5), 3), ((3.0, 1.0), 2), ((2.0, 2.0), 2), ((1.0, 1.0), 1)],
    ids=["dual", "text-only", "equal", "none"],
)
def test_guidance_is_one_forward_pass_per_step_over_the_conditionings_it_needs(
    guidance: tuple[float, float], branches: int
) -> None:
    """Three conditionings in general, two when one guidance weight vanishes, one conditional forward
    at 1.0 / 1.0; the guided prediction is the same as evaluating all three and combining them."""
    cfg = get_config("tiny", text_guidance=guidance[0], image_guidance=guidance[1], sample_steps=3)
    model = GoalDiffusion(cfg).eval()
    batches = []
    model.unet.register_forward_hook(lambda _m, inp, _out: batches.append(inp[0].shape[0]))
    text = get_text_encoder("cpu")
    emb, null = text.encode(["open the drawer", "close the drawer"]), text.encode([""])
    image = torch.rand(2, 3, cfg.image_size, cfg.image_size, generator=torch.Generator().manual_seed(2)) * 2 - 1
    out = GoalSampler(model)(image, emb.tokens, emb.mask, null.tokens, null.mask, torch.Generator().manual_seed(0))
    assert out.shape == (2, 3, 16, 16) and out.abs().max() <= 1
    assert batches == [2 * branches] * 3  # batch 2 per conditioning, once per step
    # Evaluating all three conditionings (weights that sum to one, one nudged off zero) gives the same goals.
    full = GoalSampler(GoalDiffusion(replace(cfg, image_guidance=guidance[1] + 1e-9)).eval())
    full.model.load_state_dict(model.state_dict())
    full.model.unet.register_forward_hook(lambda _m, inp, _out: batches.append(inp[0].shape[0]))
    again = full(image, emb.tokens, emb.mask, null.tokens, null.mask, torch.Generator().manual_seed(0))
    assert batches[3:] == [6] * 3 and torch.allclose(out, again, atol=1e-5)


def test_one_trailing_step_is_the_clean_estimate_from_pure_noise() -> None:
    """ "trailing" puts a single step at the last training timestep (pure noise); DDIM's old default
    "leading" puts it at timestep 0, which asks a clean-data denoiser to denoise pure noise."""
    seen = []
    for spacing, first in (("trailing", 999), ("leading", 0), (None, 0)):
        model = GoalDiffusion(get_config("tiny", sample_steps=1, timestep_spacing=spacing)).eval()
        model.unet.register_forward_hook(lambda _m, inp, _out: seen.append(int(inp[1][0])))
        text = get_text_encoder("cpu")
        emb, null = text.encode(["open the drawer"]), text.encode([""])
        GoalSampler(model)(torch.zeros(1, 3, 16, 16), emb.tokens, emb.mask, null.tokens, null.mask)
        assert seen[-1] == first
    with pytest.raises(ValueError, match="timestep_spacing"):
        get_config("tiny", timestep_spacing="uniform")
    with pytest.raises(ValueError, match="sample_steps"):
        get_config("tiny", sample_steps=0)


def test_change_target_starts_from_the_current_frame() -> None:
    """A "change"-target model whose output is zero (nothing learnt) returns the current frame exactly;
    the original "image"/"epsilon" parameterisation returns whatever the noise becomes instead."""
    text = get_text_encoder("cpu")
    emb, null = text.encode(["open the drawer"]), text.encode([""])
    image = torch.rand(1, 3, 16, 16, generator=torch.Generator().manual_seed(1)) * 2 - 1
    for params, returns_image in (({}, True), ({"target": "image", "prediction": "epsilon"}, False)):
        model = GoalDiffusion(get_config("tiny", **params)).eval()
        torch.nn.init.zeros_(model.unet.conv_out.weight)
        torch.nn.init.zeros_(model.unet.conv_out.bias)
        out = GoalSampler(model)(image, emb.tokens, emb.mask, null.tokens, null.mask, torch.Generator().manual_seed(0))
        assert torch.allclose(out, image, atol=1e-5) == returns_image


@pytest.mark.parametrize("params", [{}, {"target": "image", "prediction": "epsilon"}], ids=["change-x0", "image-eps"])
def test_tiny_model_overfits_a_few_samples(data: Path, params: dict) -> None:
    torch.manual_seed(0)
    cfg = get_config("tiny", drop_text=0.0, drop_image=0.0, drop_both=0.0, **params)
    ds = GoalGenDataset.from_folder(data, config=GoalGenDataConfig(cfg.image_size, cfg.goal_offset))
    batch = [ds[i] for i in np.linspace(0, len(ds) - 1, 4).astype(int)]
    image = to_unit(torch.from_numpy(np.stack([s["image"] for s in batch])))
    goal = to_unit(torch.from_numpy(np.stack([s["goal"] for s in batch])))
    text = get_text_encoder("cpu")
    emb, null = text.encode([s["instruction"] for s in batch]), text.encode([""])
    model, sched = GoalDiffusion(cfg), noise_scheduler(cfg)
    args = (image, goal, emb.tokens, emb.mask, null.tokens, null.mask)

    def fixed_loss() -> float:
        with torch.no_grad():
            losses = [diffusion_loss(model, cfg, sched, *args, torch.Generator().manual_seed(k)) for k in range(8)]
        return float(torch.stack(losses).mean())

    before = fixed_loss()
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3)
    for _ in range(120):
        opt.zero_grad()
        diffusion_loss(model, cfg, sched, *args).backward()
        opt.step()
    after = fixed_loss()
    assert after < before / 4, (before, after)


def test_a_sampler_timestep_share_trains_that_share_where_the_sampler_evaluates() -> None:
    """With the one-step trailing sampler every closed-loop goal comes from timestep 999; a share of 0.5
    puts about half of each batch there (uniform DDPM training: about 1 in 1000), the rest uniform."""
    seen: list[torch.Tensor] = []

    class Recorder(torch.nn.Module):
        def forward(self, noisy, t, *_):
            seen.append(t.clone())
            return torch.zeros_like(noisy)

    assert sampler_timesteps(get_config("tiny")).tolist() == [999]
    assert sampler_timesteps(get_config("tiny", sample_steps=4)).tolist() == [999, 749, 499, 249]
    b, args = (
        4000,
        (torch.zeros(4000, 3, 2, 2), torch.zeros(4000, 3, 2, 2), torch.zeros(4000, 1, 8), torch.ones(4000, 1)),
    )
    null = (torch.zeros(1, 1, 8), torch.ones(1, 1))
    for share in (0.0, 0.5):
        cfg = get_config("tiny", sampler_timestep_share=share)
        focus = sampler_timesteps(cfg) if share else None
        diffusion_loss(Recorder(), cfg, noise_scheduler(cfg), *args, *null, torch.Generator().manual_seed(0), focus)
        at_last = float((seen[-1] == 999).float().mean())
        assert at_last == pytest.approx(share, abs=0.03), (share, at_last)
        assert len(seen[-1]) == b and int(seen[-1].min()) < 100  # the others stay spread over all timesteps
    with pytest.raises(ValueError, match="sampler_timestep_share"):
        get_config("tiny", sampler_timestep_share=1.5)


def test_tuple_fields_are_set_as_comma_separated_values() -> None:
    """`--set goal_offset=1000,1000` (a goal at the episode's end: the offset is clamped to its last
    frame) and `--set block_out_channels=...` parse to the tuples the fields hold; a wrong count or type
    is refused with the setting named."""
    cfg = get_config("tiny").with_settings(["goal_offset=1000,1000", "block_out_channels=8,16"])
    assert cfg.goal_offset == (1000, 1000) and cfg.block_out_channels == (8, 16)
    assert type(cfg).from_json(json.loads(cfg.dumps())) == cfg
    with pytest.raises(ValueError, match=r"'goal_offset=7': expected 2 comma-separated values"):
        get_config("tiny").with_settings(["goal_offset=7"])
    with pytest.raises(ValueError, match=r"'block_out_channels=8,x': expected a value of type int"):
        get_config("tiny").with_settings(["block_out_channels=8,x"])


def test_cli_sets_a_model_field_and_starts_from_another_run(data: Path, tmp_path: Path) -> None:
    """`--set FIELD=VALUE` lands in the saved config; `--init RUN` starts from that run's EMA weights
    (the first step's update is small, so the result is far closer to them than a fresh model is);
    a policy checkpoint or a different size is refused with a line that names --init."""
    base = ["train", "goalgen", "--data", str(data), "--config", "tiny", "--batch-size", "4", "--quiet"]
    assert main([*base, "--out", str(tmp_path / "a"), "--steps", "2", "--set", "sampler_timestep_share=0.25"]) == 0
    saved = json.loads((tmp_path / "a/checkpoints/step_00000002/config.json").read_text())["model"]
    assert saved["sampler_timestep_share"] == 0.25
    start = GoalGenerator.from_checkpoint(tmp_path / "a").model.state_dict()
    assert (
        main([*base, "--out", str(tmp_path / "b"), "--steps", "1", "--lr", "1e-6", "--init", str(tmp_path / "a")]) == 0
    )
    after = GoalGenerator.from_checkpoint(tmp_path / "b").model.state_dict()
    fresh = GoalDiffusion(get_config("tiny")).state_dict()

    def distance(w: dict) -> float:
        return sum(float((w[k].float() - start[k].float()).abs().sum()) for k in start)

    assert distance(after) < distance(fresh) / 100
    with pytest.raises(SystemExit, match=r"--init .*not a goal generator"):
        main([*base, "--out", str(tmp_path / "c"), "--steps", "1", "--init", str(pretrained_dir("default", "policy"))])
    with pytest.raises(SystemExit, match=r"--init .*do not fit"):
        main([*base, "--out", str(tmp_path / "d"), "--steps", "1", "--init", "default"])  # the shipped one is cpu-sized
    with pytest.raises(SystemExit, match=r"--set 'nonsense=1'"):
        main([*base, "--out", str(tmp_path / "e"), "--steps", "1", "--set", "nonsense=1"])


def test_a_past_offset_model_reads_the_frame_that_far_back(data: Path, tmp_path: Path) -> None:
    """With `past_offset` P the samples carry the frame P steps back (the first frame where there is
    none), a current-frame run starts such a model through `--init` as exactly itself (the past
    frame's input weights at zero), and once those weights move the past frame changes the goal,
    while no past frame means the current one (a still scene)."""
    plain = GoalGenDataset.from_folder(data, Selection(split="all"), GoalGenDataConfig(16))
    with_past = GoalGenDataset.from_folder(data, Selection(split="all"), GoalGenDataConfig(16, past_offset=2))
    for i in (0, 1, 2, 5):
        sample = with_past[i]
        assert sample["past_frame"] == max(sample["frame"] - 2, 0)
        np.testing.assert_array_equal(sample["past"], plain[i - (sample["frame"] - sample["past_frame"])]["image"])
    assert "past" not in plain[0]
    with pytest.raises(ValueError, match="past_offset"):
        get_config("tiny", past_offset=-1)

    base = ["train", "goalgen", "--data", str(data), "--config", "tiny", "--batch-size", "4", "--quiet"]
    assert main([*base, "--out", str(tmp_path / "a"), "--steps", "2"]) == 0
    old = GoalGenerator.from_checkpoint(tmp_path / "a", device="cpu")
    task = GoalGenTask(data, get_config("tiny", past_offset=2), progress=False, init=tmp_path / "a")  # as --init does
    new = GoalGenerator(task.build_model(), device="cpu")
    assert new.config.past_offset == 2 and new.model.unet.conv_in.in_channels == 9
    frames = np.stack([with_past[i]["image"].transpose(1, 2, 0) for i in (3, 9)])
    moved = np.stack([with_past[i]["past"].transpose(1, 2, 0) for i in (3, 9)])
    start = old.generate(frames, "open the drawer", 0.3, seed=1).astype(int)
    same = new.generate(frames, "open the drawer", 0.3, seed=1, past=moved).astype(int)
    assert np.abs(same - start).max() <= 1  # float rounding of a wider convolution, never more

    with torch.no_grad():
        new.model.unet.conv_in.weight[:, 6:].normal_(0, 0.5, generator=torch.Generator().manual_seed(0))
    still = new.generate(frames, "open the drawer", 0.3, seed=1)
    np.testing.assert_array_equal(new.generate(frames, "open the drawer", 0.3, seed=1, past=frames), still)
    assert not np.array_equal(new.generate(frames, "open the drawer", 0.3, seed=1, past=moved), still)
    with pytest.raises(ValueError, match="past must have the images' shape"):
        new.generate(frames, "open the drawer", 0.3, past=moved[:1])
    weights = widen_input(old.model.state_dict(), new.model)
    assert weights["unet.conv_in.weight"].shape == new.model.unet.conv_in.weight.shape
    image = torch.zeros(1, 3, 16, 16)
    assert conditioning(image, None, new.config).shape[1] == 6 and conditioning(image, None, old.config) is image


def test_checkpoint_round_trip_grid_and_rerun_log(data: Path, tmp_path: Path) -> None:
    task = GoalGenTask(data, get_config("tiny"))
    result = Trainer(task, tiny_train(2, sample_every=2), tmp_path / "run", progress=False).fit()
    gen = GoalGenerator.from_checkpoint(tmp_path / "run")
    loaded, trained = gen.model.state_dict(), result.ema_model.state_dict()
    assert loaded.keys() == trained.keys() and all(torch.equal(loaded[k], trained[k]) for k in loaded)
    frame = np.zeros((32, 32, 3), np.uint8)
    a = gen.generate(np.stack([frame, frame]), ["open the drawer", "close the drawer"], [0.0, 0.5], seed=3)
    b = gen.generate(np.stack([frame, frame]), ["open the drawer", "close the drawer"], [0.0, 0.5], seed=3)
    assert a.shape == (2, 16, 16, 3) and a.dtype == np.uint8 and np.array_equal(a, b)
    assert gen.generate(frame, "open the drawer", 0.2, seed=1).shape == (16, 16, 3)
    fast = GoalGenerator.from_checkpoint(tmp_path / "run", sampler="dpm", sample_steps=2)
    assert (fast.config.sampler, fast.config.sample_steps) == ("dpm", 2)
    with pytest.raises(ValueError, match="overridden"):
        GoalGenerator.from_checkpoint(tmp_path / "run", image_size=32)
    # The 16-pixel samples are enlarged 8x, each pixel repeated: 3 columns of 128-pixel tiles.
    grid = cv2.imread(str(tmp_path / "run/samples/step_00000002.png"))
    assert grid.shape[1] == 3 * 128 and grid.shape[0] % 128 == 0
    assert np.array_equal(grid, np.repeat(np.repeat(grid[::8, ::8], 8, axis=0), 8, axis=1))
    [rrd] = (tmp_path / "run/samples").glob("*.rrd")
    entities = {c.entity_path for c in rerun.chunk.RrdReader(rrd).stream().to_chunks()}
    assert {"/held_out/grid", "/held_out/prompts"} <= entities
    with pytest.raises(ValueError, match="not a goal generator"):
        cfg = json.loads((result.checkpoint / "config.json").read_text())
        (result.checkpoint / "config.json").write_text(json.dumps(cfg | {"task": "policy"}))
        GoalGenerator.from_checkpoint(result.checkpoint)


def test_resumed_goalgen_run_matches_an_uninterrupted_one(data: Path, tmp_path: Path) -> None:
    """A run killed right after its step-2 checkpoint (the folder holds just that checkpoint; the SIGKILL
    itself is exercised on the toy task in test_train.py) resumes to the uninterrupted run's weights."""
    cfg = get_config("tiny")
    straight = Trainer(GoalGenTask(data, cfg), tiny_train(4), tmp_path / "a", progress=False).fit()
    shutil.copytree(tmp_path / "a/checkpoints/step_00000002", tmp_path / "b/checkpoints/step_00000002")
    resumed = Trainer(GoalGenTask(data, cfg), tiny_train(4), tmp_path / "b", progress=False).fit(resume=True)
    assert resumed.step == 4
    for (name, p), q in zip(straight.model.state_dict().items(), resumed.model.state_dict().values(), strict=True):
        assert torch.allclose(p, q, atol=1e-6), name


def test_cli_trains_and_evaluates(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = tmp_path / "cli-run"
    args = ["train", "goalgen", "--data", str(data), "--out", str(run), "--config", "tiny", "--steps", "2", "--quiet"]
    assert main([*args, "--batch-size", "4", "--no-progress"]) == 0
    assert json.loads((run / "checkpoints/step_00000002/config.json").read_text())["model"]["use_progress"] is False
    with pytest.raises(SystemExit, match=r"already|exist|checkpoint"):
        main([*args, "--batch-size", "4"])  # a fresh run into a used folder is refused
    capsys.readouterr()
    assert main(["eval", "--goal-images", "--goalgen", str(run), "--data", str(data), "--split", "all",
                 "--samples", "5", "--json", "--quiet", "--text-guidance", "3"]) == 0  # fmt: skip
    report = json.loads(capsys.readouterr().out)  # the whole of stdout is the JSON report
    assert list(report) == ["generated", "copy_current_frame", "settings"]
    for source in ("generated", "copy_current_frame"):
        assert list(report[source]) == ["full", "changed"]
        for region in report[source].values():
            assert {"n", "mse", "psnr", "ssim"} <= set(region)
    full, copy = report["generated"]["full"], report["copy_current_frame"]["full"]
    assert full["n"] == 5 and full["mse"] > 0 and 0 < full["psnr"] < 100 and -1 <= full["ssim"] <= 1
    assert full["psnr"] == pytest.approx(10 * np.log10(255**2 / full["mse"]))  # PSNR of the mean MSE
    # Two steps of training are far from copying the frame; 7 steps ahead the copy is structurally close.
    assert copy["n"] == 5 and copy["ssim"] > 0.5 and copy["mse"] < full["mse"]
    changed = report["copy_current_frame"]["changed"]
    assert 0 < changed["n"] <= 5 and changed["mse"] > copy["mse"]  # copying is worst exactly where things move
    assert report["generated"]["changed"]["n"] == changed["n"]  # the same frames
    assert report["settings"]["use_progress"] is False and report["settings"]["text_guidance"] == 3
    with pytest.raises(SystemExit, match="needs --goalgen"):
        main(["eval", "--goal-images", "--data", str(data)])


def test_goal_images_name_split_when_the_held_out_side_is_empty(data: Path, tmp_path: Path) -> None:
    """A folder whose episodes all hash to the train side: the default --split heldout has nothing."""
    small = tmp_path / "small"
    small.mkdir()
    for path, meta in select_episodes(data).episodes:
        if not is_held_out(meta.id, 0.1):
            shutil.copy(path, small / path.name)
    assert any(small.iterdir())
    with pytest.raises(SystemExit, match=r"heldout.*--split all"):
        main(["eval", "--goal-images", "--goalgen", "default", "--data", str(small), "--quiet"])


def test_goal_images_of_the_shipped_default(data: Path, capsys: pytest.CaptureFixture) -> None:
    """`--goalgen default` (offered by --help) is the shipped checkpoint here too; text output names
    what each PSNR averages."""
    assert main(["eval", "--goal-images", "--goalgen", "default", "--data", str(data), "--split", "all",
                 "--samples", "2", "--quiet"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "generated, changed region" in out and "of the mean MSE" in out and "mean of each frame's PSNR" in out


def test_training_uses_every_episode_when_all_fall_on_the_held_out_side(data: Path) -> None:
    task = GoalGenTask(data, get_config("tiny"), Selection(holdout=0.999))
    ids = sorted(m.id for _, m in select_episodes(data).episodes)
    train_side = [i for i in ids if not is_held_out(i, 0.999)]
    assert sorted({e.meta.id for e in task.dataset().episodes}) == (train_side or ids)


def _option_helps(help_text: str) -> dict[str, str]:
    """``--flag``: its help text, from argparse's --help output (the help may start on the next line)."""
    helps: dict[str, str] = {}
    flag = None
    for line in help_text.split("options:", 1)[1].splitlines():
        if re.match(r"^  -", line):
            flag, _, rest = line.strip().partition("  ")
            helps[flag] = rest.strip()
        elif flag is not None and line.strip():
            helps[flag] = f"{helps[flag]} {line.strip()}".strip()
    return helps


@pytest.mark.parametrize("model", ["goalgen", "policy"])
def test_every_train_flag_says_what_it_does(model: str, capsys) -> None:
    with pytest.raises(SystemExit):
        main(["train", model, "--help"])
    helps = _option_helps(capsys.readouterr().out)
    assert len(helps) > 10
    bare = {flag: text for flag, text in helps.items() if not text or text.startswith("(default")}
    assert not bare, bare
    if model == "policy":
        assert helps["--stage {video,pretrain,finetune,locator}"].endswith("default pretrain)")
