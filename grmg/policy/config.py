"""The policy's architecture and loss settings, and the named sizes.

One frozen dataclass rebuilds the model: it is what a checkpoint's ``config.json`` stores under
"model", so ``from_json`` refuses unknown fields (a typo must not silently become a default), and its
defaults are those of the earliest checkpoints (a ViT learnt from scratch, no absolute pose), so they
keep loading. ``tiny`` and ``tiny-lite0`` exist for tests (a forward in milliseconds); ``cpu``, the
shipped size, reads 64 px cameras through the frozen ImageNet backbone and trains in under an hour
on two CPU cores from cached features; ``cpu-vit`` is the earlier ViT default, the backbone's
control; ``gpu`` is the backbone at 128 / 96 px with a wider, deeper trunk.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from grmg.datasets.policy_dataset import KEYPOSE_PHASES
from grmg.jsonconfig import JsonConfig
from grmg.policy.backbone import CUTS

_POSITIVE = (
    "image_size",
    "history",
    "chunk",
    "d_model",
    "layers",
    "heads",
    "patch",
    "enc_dim",
    "enc_layers",
    "enc_heads",
    "resampler_tokens",
    "resampler_layers",
    "obs_tokens",
    "latent",
    "cvae_dim",
    "cvae_layers",
    "aux_heads",
    "dec_patch",
    "dec_dim",
    "dec_layers",
    "static_size",
    "wrist_size",
    "goal_size",
    "feature_copies",
    "locator_dim",
    "locator_keypoints",
)
BACKBONES = ("", *CUTS)
ARM_LOSSES = ("smooth_l1", "l1")
LOCATOR_HEADS = ("keypoints", "cells")


@dataclass(frozen=True)
class PolicyConfig(JsonConfig):
    # Data shape (must match the dataset's PolicyDataConfig).
    image_size: int = 64
    history: int = 10  # h: steps of observation history
    chunk: int = 5  # k: actions predicted per step
    # GPT trunk.
    d_model: int = 128
    layers: int = 4
    heads: int = 4
    mlp_ratio: float = 4.0
    dropout: float = 0.0
    # Image encoder (a ViT shared by both cameras and the goal) and its perceiver resampler.
    patch: int = 8
    enc_dim: int = 64
    enc_layers: int = 2
    enc_heads: int = 4
    resampler_tokens: int = 4  # tokens per image after resampling
    resampler_layers: int = 1
    shift_augment: int = 4  # training-time random shift of the input images, in pixels (0: off)
    goal_dropout: float = 0.0  # training: share of windows whose goal is their current frame (PolicyDataConfig)
    generated_goals: float = 0.0  # training: share of windows whose goal the goal generator made from a
    # frame just before it, as in closed loop (grmg/policy/generated_goals.py; needs a backbone)
    # Frozen pretrained backbone (grmg/policy/backbone.py) instead of the ViT: "" trains the ViT from
    # scratch on image_size pixels; "efficientnet-lite0" ("-s8") feeds the resampler the frozen
    # ImageNet network's stride-16 (stride-8) features of each camera at its own size, computed once
    # per frame and cached in training (grmg/policy/features.py). image_size is then only the
    # future-frame head's size. The cell counts below are the stride-16 cut's.
    backbone: str = ""
    static_size: int = 64  # px fed to the backbone: the static camera (4x4 feature cells)
    wrist_size: int = 64  # the wrist camera (4x4)
    goal_size: int = 64  # the goal image, at the goal generator's resolution (4x4); at static_size
    # the goal's features are the static camera's, cached once
    feature_copies: int = 2  # cached feature copies per frame in training: one clean, the rest jittered
    film: bool = True  # the instruction scales and shifts the feature cells and steers the resampler
    keypoints: int = 0  # spatial-softmax keypoints per image added to its tokens as coordinates (0: none)
    absolute_state: bool = False  # also feed the EE pose in the world frame and its height above the table
    # Query tokens per step.
    obs_tokens: int = 2  # [OBS] tokens feeding the future-image decoder
    # cVAE action head.
    latent: int = 32
    cvae_dim: int = 64
    cvae_layers: int = 1
    aux_heads: int = 4  # attention heads of the small cVAE and future-decoder transformers
    # Future-image decoder (predicts frame t + future_offset of both cameras from the [OBS] tokens).
    future_offset: int = 3
    dec_patch: int = 16
    dec_dim: int = 64
    dec_layers: int = 1
    # Ablations (docs/architecture.md, "Policy"): w/o text = goal image only; w/o image = text only (GR-1-like).
    use_text: bool = True
    use_goal_image: bool = True
    # Input/target scales, so the network sees values of order one (see grmg/policy/state.py).
    state_pos_scale: float = 0.1  # m: EE displacement within the window
    gripper_scale: float = 0.08  # m: the fully open width
    action_pos_scale: float = 0.05  # m per step: the expert moves at most 4.5 cm per step
    action_rot_scale: float = 0.3  # rad per step: the expert turns at most 0.3 rad per step
    action_yaw_scale: float = 0.0  # rad per step for the yaw alone (0: action_rot_scale); the expert's
    # yaw steps spread ~8x wider than its roll and pitch corrections, so one scale for all three
    # leaves roll and pitch near zero in the loss when the scales are set to the actions' spread
    arm_loss: str = "smooth_l1"  # or "l1", ACT's choice, with the scales set to the spread of each dimension
    keypose_scale: float = 0.02  # m: the next keypose's offset from the EE is divided by this (L1 beyond it)
    keypose_input: bool = False  # the action head also reads a next keypose: the true one in training,
    # jittered by keypose_noise, and in closed loop the head's own estimate, which the agent latches
    # at the start of each gripper phase (grmg/agents/grmg_agent.py); needs w_keypose > 0
    keypose_noise: float = 0.01  # m: standard deviation of that jitter per axis, one draw per window
    # Which gripper phase a training step's keypose (and the command the locator is told) belongs to.
    # "own": the phase of the step's own command, so the step that closes the fingers already sees the
    # next opening. "continued": the phase of the command the step continues (the previous step's), as
    # the agent latches it in closed loop: the step that closes sees the closing point, where the arm
    # now is. With "own" no training step that closes reads a keypose at the arm, yet that is what the
    # agent feeds when it should close, so whether a trunk closes at all there is left to other cues.
    keypose_phase: str = "own"
    # Where the keypose estimate comes from: 0, the keypose head on the trunk's [ACT] token; N, a
    # locator (grmg/policy/locator.py) that reads only the current static frame at N px through the
    # stride-8 cut, the instruction and the fingers' opening: never the goal image, whose gripper-at-the-
    # block shortcut the trunk learns instead of finding the block in the scene. Needs w_keypose > 0.
    locator_size: int = 0
    locator_dim: int = 64  # the locator's width per feature cell
    locator_keypoints: int = 16  # its spatial-softmax keypoints
    # "keypoints": spatial-softmax keypoints and an MLP, one estimate per phase; "cells": a mixture over
    # the cells, each with its own keypose on the camera ray through it, which picks one of several
    # candidate blocks where the other averages them (grmg/policy/locator.py)
    locator_head: str = "keypoints"
    # Loss weights (docs/architecture.md, "Policy").
    w_arm: float = 1.0
    w_gripper: float = 0.01
    w_kl: float = 1.0
    w_future_static: float = 0.1
    w_future_wrist: float = 0.1
    w_progress: float = 1.0
    w_keypose: float = 0.0  # the next-keypose head's term (grmg/policy/heads.py); 0: no head at all

    def __post_init__(self) -> None:
        for name in _POSITIVE:
            if getattr(self, name) < 1:
                raise ValueError(f"PolicyConfig.{name} must be at least 1, got {getattr(self, name)}")
        for size, what in ((self.patch, "patch"), (self.dec_patch, "dec_patch")):
            if self.image_size % size:
                raise ValueError(f"PolicyConfig.{what}={size} must divide image_size={self.image_size}")
        widths = (
            (self.d_model, self.heads, "d_model"),
            (self.enc_dim, self.enc_heads, "enc_dim"),
            (self.cvae_dim, self.aux_heads, "cvae_dim"),
            (self.dec_dim, self.aux_heads, "dec_dim"),
        )
        for dim, heads, what in widths:
            if dim % heads:
                raise ValueError(f"PolicyConfig.{what}={dim} must be divisible by its head count {heads}")
        if self.backbone not in BACKBONES:
            raise ValueError(f"PolicyConfig.backbone must be one of {BACKBONES}, got {self.backbone!r}")
        if self.arm_loss not in ARM_LOSSES:
            raise ValueError(f"PolicyConfig.arm_loss must be one of {ARM_LOSSES}, got {self.arm_loss!r}")
        if self.shift_augment < 0 or self.future_offset < 0 or self.keypoints < 0 or self.w_keypose < 0:
            raise ValueError("PolicyConfig.shift_augment, future_offset, keypoints and w_keypose must be >= 0")
        if self.keypose_input and self.w_keypose <= 0:
            raise ValueError("PolicyConfig.keypose_input needs w_keypose > 0: the estimate comes from the keypose head")
        if not 0 <= self.goal_dropout <= 1:
            raise ValueError(f"PolicyConfig.goal_dropout must be in 0..1, got {self.goal_dropout}")
        if not 0 <= self.generated_goals <= 1:
            raise ValueError(f"PolicyConfig.generated_goals must be in 0..1, got {self.generated_goals}")
        if self.generated_goals and not self.backbone:
            raise ValueError(
                "PolicyConfig.generated_goals needs a backbone: the generated goals are cached as its features"
            )
        if self.locator_size < 0:
            raise ValueError(f"PolicyConfig.locator_size must be >= 0, got {self.locator_size}")
        if self.keypose_phase not in KEYPOSE_PHASES:
            raise ValueError(f"PolicyConfig.keypose_phase must be one of {KEYPOSE_PHASES}, got {self.keypose_phase!r}")
        if self.locator_head not in LOCATOR_HEADS:
            raise ValueError(f"PolicyConfig.locator_head must be one of {LOCATOR_HEADS}, got {self.locator_head!r}")
        if self.locator_size and (self.w_keypose <= 0 or not self.backbone):
            raise ValueError(
                "PolicyConfig.locator_size needs w_keypose > 0 (its loss) and a backbone (its cached features)"
            )
        if self.keypose_noise < 0:
            raise ValueError(f"PolicyConfig.keypose_noise must be >= 0, got {self.keypose_noise}")
        if self.keypose_scale <= 0:
            raise ValueError(f"PolicyConfig.keypose_scale must be positive, got {self.keypose_scale}")

    @property
    def input_size(self) -> int | None:
        """The camera resolution an agent should keep its frames at: the ViT's ``image_size``; None
        with a backbone, which resizes each camera from the frame as rendered straight to its own
        size, as the feature cache does from the recorded frames (resizing to the largest size first
        would blur the smaller ones differently from training)."""
        return None if self.backbone else self.image_size

    def with_(self, **changes: Any) -> PolicyConfig:
        return dataclasses.replace(self, **changes)


_TINY = PolicyConfig(
    image_size=16,
    history=3,
    chunk=2,
    d_model=32,
    layers=2,
    heads=2,
    patch=8,
    enc_dim=16,
    enc_layers=1,
    enc_heads=2,
    resampler_tokens=2,
    obs_tokens=1,
    latent=8,
    cvae_dim=16,
    aux_heads=2,
    dec_patch=8,
    dec_dim=16,
    shift_augment=0,
)

CONFIGS: dict[str, PolicyConfig] = {
    "tiny": _TINY,
    # The tiny ViT's sizes with the frozen backbone instead (tests of the backbone path).
    "tiny-lite0": _TINY.with_(
        backbone="efficientnet-lite0", absolute_state=True, static_size=32, wrist_size=16, goal_size=32
    ),
    # The shipped size: frozen ImageNet features, so the CPU trains only the resampler, trunk and heads.
    "cpu": PolicyConfig(
        image_size=32,
        history=4,
        chunk=5,
        layers=3,
        resampler_tokens=2,
        obs_tokens=1,
        enc_layers=1,
        backbone="efficientnet-lite0",
        absolute_state=True,
        dec_patch=8,
        w_gripper=0.1,
    ),
    # The earlier default: a small ViT learnt from scratch on 64 px (the pretrained encoder's control).
    "cpu-vit": PolicyConfig(),
    "gpu": PolicyConfig(
        backbone="efficientnet-lite0",
        absolute_state=True,
        static_size=128,
        wrist_size=96,
        goal_size=64,
        feature_copies=4,
        image_size=64,
        d_model=384,
        layers=12,
        heads=6,
        dropout=0.1,
        patch=16,
        enc_dim=192,
        enc_layers=6,
        enc_heads=6,
        resampler_tokens=9,
        resampler_layers=2,
        shift_augment=8,
        obs_tokens=4,
        cvae_dim=128,
        cvae_layers=2,
        dec_patch=16,
        dec_dim=128,
        dec_layers=2,
    ),
}


def get_config(name: str) -> PolicyConfig:
    if name not in CONFIGS:
        raise ValueError(f"unknown policy config {name!r}; choose one of {sorted(CONFIGS)}")
    return CONFIGS[name]
