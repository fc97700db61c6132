"""The policy network's behaviour: causal prefix, cVAE z = 0 path, null text, ablation switches, loss
masking. Every "unchanged" below is checked against a control in which the same perturbation does
change the output, so none of them could pass by the model ignoring everything."""

from __future__ import annotations

import pytest
import torch

from grmg.policy.config import get_config
from grmg.policy.losses import policy_loss, training_forward
from grmg.policy.model import PolicyModel, PolicyOutput
from grmg.policy.state import normalise_arm

TINY = get_config("tiny")


def make_batch(cfg=TINY, b: int = 3, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    h, k, s = cfg.history, cfg.chunk, cfg.image_size
    img = lambda *shape: torch.randint(0, 256, shape, generator=g, dtype=torch.uint8)  # noqa: E731
    states = torch.randn(b, h, 15, generator=g) * 0.1
    states[..., 3] += 1.0  # near-identity quaternions
    actions = torch.randn(b, h, k, 7, generator=g) * 0.02
    actions[..., 6] = (torch.rand(b, h, k, generator=g) > 0.5).float()
    return {
        "static": img(b, h, 3, s, s),
        "wrist": img(b, h, 3, s, s),
        "future_static": img(b, h, 3, s, s),
        "future_wrist": img(b, h, 3, s, s),
        "goal": img(b, 3, s, s),
        "states": states,
        "actions": actions,
        "command": actions[..., 0, 6],  # the dataset's, for the default keypose_phase ("own")
        "action_mask": torch.ones(b, h, k, dtype=torch.bool),
        "step_mask": torch.ones(b, h, dtype=torch.bool),
        "future_static_mask": torch.ones(b, h, dtype=torch.bool),
        "future_wrist_mask": torch.ones(b, h, dtype=torch.bool),
        "progress": torch.rand(b, h, generator=g),
        "progress_mask": torch.ones(b, h, dtype=torch.bool),
        "text": torch.randn(b, 384, generator=g),
        "has_text": torch.ones(b, dtype=torch.bool),
    }


def inputs(batch: dict, t: int | None = None) -> tuple:
    t = t or batch["static"].shape[1]
    keys = ("static", "wrist", "states")
    return (*(batch[k][:, :t] for k in keys), batch["goal"], batch["text"], batch["has_text"])


def train_kw(batch: dict, t: int | None = None) -> dict:
    t = t or batch["static"].shape[1]
    return {"actions": batch["actions"][:, :t], "action_mask": batch["action_mask"][:, :t], "decode_future": True}


def run(model: PolicyModel, batch: dict, steps: int | None = None, train_inputs: bool = False) -> PolicyOutput:
    return model(*inputs(batch, steps), **(train_kw(batch, steps) if train_inputs else {}))


def outputs(out: PolicyOutput) -> torch.Tensor:
    return torch.cat([out.arm.flatten(1), out.gripper_logit.flatten(1), out.progress.flatten(1)], 1)


@pytest.fixture
def model() -> PolicyModel:
    torch.manual_seed(0)
    return PolicyModel(TINY).eval()


def test_shorter_history_is_the_prefix_of_a_full_forward(model: PolicyModel) -> None:
    batch = make_batch()
    full = run(model, batch)
    for t in range(1, TINY.history):
        short = run(model, batch, steps=t)
        assert torch.allclose(short.arm, full.arm[:, :t], atol=1e-5)
        assert torch.allclose(short.progress, full.progress[:, :t], atol=1e-6)
    # ... and a later step really does depend on the earlier ones (control).
    changed = dict(batch, static=batch["static"].clone())
    changed["static"][:, 0] = 255 - changed["static"][:, 0]
    assert not torch.allclose(run(model, changed).arm[:, -1], full.arm[:, -1], atol=1e-5)
    with pytest.raises(ValueError, match="longer than the model's h"):
        run(model, make_batch(TINY.with_(history=TINY.history + 1)))


def test_z_is_zero_at_inference_and_sampled_in_training(model: PolicyModel) -> None:
    batch = make_batch()
    plain = run(model, batch)
    assert plain.mu is None and plain.future is None
    with_chunks = run(model, batch, train_inputs=True)  # eval mode: posterior computed, z still 0
    assert torch.equal(with_chunks.arm, plain.arm) and with_chunks.mu is not None
    feats = {}  # the [ACT] features the head received, to rebuild its z = 0 decode by hand
    hook = model.action_head.register_forward_pre_hook(lambda m, args: feats.update(act=args[0]))
    run(model, batch)
    hook.remove()
    arm, grip = model.action_head.decode(feats["act"], torch.zeros(feats["act"].shape[0], TINY.latent))
    assert torch.equal(arm.unflatten(0, plain.arm.shape[:2]), plain.arm)
    assert torch.equal(grip.unflatten(0, plain.arm.shape[:2]), plain.gripper_logit)
    model.train()
    torch.manual_seed(1)
    sampled = run(model, batch, train_inputs=True)
    assert not torch.allclose(sampled.arm, plain.arm, atol=1e-4)  # z drawn from the posterior
    assert sampled.mu.shape == (3, TINY.history, TINY.latent)
    # A sample's own noise (the dataset's draw) replaces the generator's: z = mu + noise * sigma.
    noise = torch.randn(3, TINY.history, TINY.latent)
    given = [model(*inputs(batch), **train_kw(batch), latent_noise=noise) for _ in range(2)]
    assert torch.equal(given[0].arm, given[1].arm) and not torch.allclose(given[0].arm, sampled.arm, atol=1e-4)
    zero = model(*inputs(batch), **train_kw(batch), latent_noise=torch.zeros_like(noise))  # z = mu = 0 here:
    assert torch.allclose(zero.arm, plain.arm, atol=1e-6)  # the posterior starts as the prior


def test_null_text_rows_ignore_the_embedding(model: PolicyModel) -> None:
    batch = make_batch()
    batch["has_text"] = torch.tensor([True, False, True])
    other = dict(batch, text=torch.randn(3, 384))
    a, b = outputs(run(model, batch)), outputs(run(model, other))
    assert torch.equal(a[1], b[1])  # the no-text row uses the null token whatever embedding is passed
    assert not torch.allclose(a[0], b[0]) and not torch.allclose(a[2], b[2])  # text rows do read it
    all_null = dict(batch, has_text=torch.zeros(3, dtype=torch.bool))
    assert not torch.allclose(outputs(run(model, all_null))[0], a[0])  # null differs from the text


@pytest.mark.parametrize(
    ("switch", "key"),
    [("use_text", "text"), ("use_goal_image", "goal")],
)
def test_ablation_switches_remove_their_input(switch: str, key: str) -> None:
    batch = make_batch()
    other = dict(batch)
    if key == "text":
        other["text"], other["has_text"] = torch.randn(3, 384), torch.tensor([True, False, True])
    else:
        other["goal"] = torch.randint(0, 256, batch["goal"].shape, dtype=torch.uint8)
    torch.manual_seed(0)
    full = PolicyModel(TINY).eval()
    assert not torch.allclose(outputs(run(full, batch)), outputs(run(full, other)))  # control
    torch.manual_seed(0)
    ablated = PolicyModel(TINY.with_(**{switch: False})).eval()
    assert torch.equal(outputs(run(ablated, batch)), outputs(run(ablated, other)))
    if key == "goal":
        assert ablated.layout.length(TINY.history) == full.layout.length(TINY.history) - TINY.resampler_tokens


def test_loss_terms_and_masking(model: PolicyModel) -> None:
    model.train()
    batch = make_batch()
    batch["action_mask"][0, -1, 1:] = False
    batch["step_mask"][1, -1] = False
    batch["action_mask"][1, -1] = False
    batch["future_static_mask"][2, 1:] = False
    batch["future_wrist_mask"][1] = False
    batch["progress_mask"][0] = False
    torch.manual_seed(3)
    total, terms = policy_loss(run(model, batch, train_inputs=True), batch, TINY)
    assert set(terms) == {"arm", "gripper", "kl", "progress", "future_static", "future_wrist"}
    weighted = terms["arm"] + 0.01 * terms["gripper"] + terms["kl"] + terms["progress"]
    weighted = weighted + 0.1 * (terms["future_static"] + terms["future_wrist"])
    assert torch.allclose(total, weighted) and all(torch.isfinite(v) for v in terms.values())
    # What the masks switch off may hold anything: the loss is the same.
    junk = {k: v.clone() for k, v in batch.items()}
    junk["actions"][0, -1, 1:] = 5.0
    junk["future_static"][2, 1:] = 0
    junk["future_wrist"][1] = 0
    junk["progress"][0] = 7.0
    torch.manual_seed(3)
    total_junk, _ = policy_loss(run(model, junk, train_inputs=True), junk, TINY)
    assert torch.allclose(total, total_junk)
    # ... while the same change to kept entries moves it (control).
    junk["progress"][1] = 7.0
    torch.manual_seed(3)
    assert not torch.allclose(policy_loss(run(model, junk, train_inputs=True), junk, TINY)[0], total)
    with pytest.raises(ValueError, match="posterior"):
        policy_loss(run(model, batch), batch, TINY)


def test_the_l1_arm_loss_is_the_mean_absolute_error_of_the_scaled_targets(model: PolicyModel) -> None:
    model.train()
    batch = make_batch()
    torch.manual_seed(3)
    out = run(model, batch, train_inputs=True)
    error = (out.arm - normalise_arm(batch["actions"], TINY)).abs()
    mask = batch["action_mask"][..., None].expand_as(error)
    _, l1 = policy_loss(out, batch, TINY.with_(arm_loss="l1"))
    _, smooth = policy_loss(out, batch, TINY)
    assert torch.allclose(l1["arm"], error[mask].mean())
    assert not torch.allclose(smooth["arm"], l1["arm"])  # the default is the SmoothL1 of the same errors
    with pytest.raises(ValueError, match="arm_loss"):
        TINY.with_(arm_loss="l2")


def test_the_keypose_head_regresses_the_scaled_offset_and_only_its_configs_have_it() -> None:
    cfg = TINY.with_(w_keypose=0.5)
    torch.manual_seed(0)
    model = PolicyModel(cfg).train()
    assert not any(n.startswith("keypose_head") for n in PolicyModel(TINY).state_dict())  # old checkpoints load
    batch = make_batch()
    batch["keypose"] = batch["states"][..., :3] + torch.tensor([0.03, -0.01, -0.3])
    batch["action_mask"][0, 1:] = False  # steps without actions are not scored
    out = run(model, batch, train_inputs=True)
    assert out.keypose is not None and out.keypose.shape == (3, cfg.history, 3)
    target = torch.tensor([1.5, -0.5, -15.0]).expand_as(out.keypose)  # the offset over keypose_scale (2 cm)
    error = torch.nn.functional.smooth_l1_loss(out.keypose, target, reduction="none").mean(-1)
    total, terms = policy_loss(out, batch, cfg)
    assert torch.allclose(terms["keypose"], error[batch["action_mask"][..., 0]].mean(), atol=1e-5)
    without = {k: v for k, v in terms.items() if k != "keypose"}
    assert "keypose" not in policy_loss(run(PolicyModel(TINY).train(), batch, train_inputs=True), batch, TINY)[1]
    weights = {"arm": 1.0, "gripper": cfg.w_gripper, "kl": 1.0, "progress": 1.0, "future_static": 0.1}
    rest = sum(weights.get(k, 0.1) * v for k, v in without.items())
    assert torch.allclose(total, rest + 0.5 * terms["keypose"])
    with pytest.raises(ValueError, match="keypose_scale"):
        TINY.with_(keypose_scale=0.0)


def test_a_keypose_input_steers_the_actions_and_defaults_to_the_heads_own_estimate() -> None:
    cfg = TINY.with_(w_keypose=1.0, keypose_input=True)
    torch.manual_seed(0)
    model = PolicyModel(cfg).eval()
    batch = make_batch(cfg)
    own = run(model, batch)
    assert own.keypose is not None
    estimate = batch["states"][..., :3] + own.keypose * cfg.keypose_scale
    given = model(*inputs(batch), keypose=estimate)
    assert torch.allclose(given.arm, own.arm, atol=1e-6)  # None means exactly "go where the head thinks"
    elsewhere = model(*inputs(batch), keypose=estimate + torch.tensor([0.05, 0.0, 0.0]))
    assert not torch.allclose(elsewhere.arm, own.arm, atol=1e-4)
    assert torch.allclose(elsewhere.keypose, own.keypose)  # the estimate never reads the input
    with pytest.raises(ValueError, match="keypose_input needs w_keypose"):
        TINY.with_(keypose_input=True)


@pytest.mark.parametrize(
    "changes",
    [{}, {"use_text": False}, {"use_goal_image": False}, {"w_keypose": 0.1}, {"w_keypose": 0.1, "keypose_input": True}],
)
def test_every_trainable_parameter_gets_a_gradient(changes: dict) -> None:
    """DDP's precondition (the trainer wraps models without find_unused_parameters), ablations included."""
    torch.manual_seed(0)
    cfg = TINY.with_(**changes)
    model = PolicyModel(cfg).train()
    batch = make_batch()
    batch["has_text"] = torch.tensor([True, False, True])
    batch["keypose"] = batch["states"][..., :3] + 0.1
    batch["keypose_jitter"] = torch.randn(3, 3)
    policy_loss(training_forward(model, batch, cfg), batch, cfg)[0].backward()
    missing = [n for n, p in model.named_parameters() if p.requires_grad and p.grad is None]
    assert not missing
    frozen = {n for n, p in model.named_parameters() if not p.requires_grad}
    expected = {"text_proj.weight", "text_proj.bias"} if "use_text" in changes else set()
    assert frozen == (expected | ({"goal_emb"} if "use_goal_image" in changes else set()))
