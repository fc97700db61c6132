"""The GR-MG policy network: a GPT-style causal transformer over goal, text, state and two cameras.

Inputs per window of T <= h steps (uint8 images, raw states; every conversion happens in here):
the goal image, the instruction's pooled MiniLM embedding, and per step the state and both camera
frames. Token order and mask: ``grmg/policy/mask.py``. Outputs per step: an action chunk (cVAE
head), progress, and (when asked, in training) the future frames of both cameras.

Text is one token per step: the projected *pooled* sentence embedding, as GR-1 feeds CLIP's. The
instruction is constant over a window, so token-level text would repeat ~10 tokens in every one of
the h steps for no new information; one token keeps the sequence (and CPU training) short.
An empty instruction (``no_text`` episodes, pretraining) and the ``no_text`` ablation both use a
learned null token; the ``no_goal_image`` ablation drops the goal tokens from the sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from grmg.policy.config import PolicyConfig
from grmg.policy.cvae import ActionCVAE
from grmg.policy.feature_encoder import FeatureEncoder
from grmg.policy.heads import FutureDecoder, KeyposeHead, ProgressHead
from grmg.policy.image_encoder import ImageEncoder, random_shift
from grmg.policy.layers import Stack
from grmg.policy.locator import Located, make_locator
from grmg.policy.mask import TokenLayout
from grmg.policy.state import keypose_estimate, keypose_offset, normalise_arm, state_dim, state_features
from grmg.text import EMBED_DIM


@dataclass
class PolicyOutput:
    arm: torch.Tensor  # (B, T, k, 6) scaled arm actions
    gripper_logit: torch.Tensor  # (B, T, k)
    progress: torch.Tensor  # (B, T) in (0, 1)
    mu: torch.Tensor | None  # (B, T, latent) posterior, when true chunks were given
    logvar: torch.Tensor | None
    future: dict[str, torch.Tensor] | None  # camera -> (B, T, P, patch*patch*3), when asked
    keypose: torch.Tensor | None = None  # (B, T, 3) scaled offset to the next keypose, with a keypose head
    located: Located | None = None  # a locator's output, whose estimate ``keypose`` is


class PolicyModel(nn.Module):
    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.config = config
        d = config.d_model
        goal_tokens = config.resampler_tokens if config.use_goal_image else 0
        self.layout = TokenLayout(goal_tokens, config.resampler_tokens, config.obs_tokens)
        # Pixels through a ViT learnt here, or frozen-backbone features through the feature encoder.
        self.images = FeatureEncoder(config) if config.backbone else ImageEncoder(config)
        self.text_proj = nn.Linear(EMBED_DIM, d)
        self.null_text = nn.Parameter(torch.randn(d) * 0.02)
        self.state_proj = nn.Linear(state_dim(config), d)
        self.slot_emb = nn.Parameter(torch.randn(self.layout.per_step, d) * 0.02)  # query slots: their whole content
        self.step_emb = nn.Parameter(torch.randn(config.history, 1, d) * 0.02)
        self.goal_emb = nn.Parameter(torch.randn(config.resampler_tokens, d) * 0.02)
        self.trunk = Stack(config.layers, d, config.heads, config.mlp_ratio, config.dropout)
        self.action_head = ActionCVAE(config)
        self.progress_head = ProgressHead(d)
        self.future_head = FutureDecoder(config)
        # Only configs that train it have the head, so earlier checkpoints keep their state dict.
        self.keypose_head = KeyposeHead(d) if config.w_keypose > 0 and not config.locator_size else None
        self.locator = make_locator(config) if config.locator_size else None
        self.keypose_in = nn.Linear(3, d) if config.keypose_input else None
        self._masks: dict[tuple[int, str], torch.Tensor] = {}
        # An ablated input's parameters stay in the state dict (a full checkpoint initialises an
        # ablation and back) but are frozen: unused parameters that expect gradients break DDP.
        self.text_proj.requires_grad_(config.use_text)
        self.goal_emb.requires_grad_(config.use_goal_image)

    def mask(self, steps: int, device: torch.device) -> torch.Tensor:
        key = (steps, str(device))
        if key not in self._masks:
            self._masks[key] = self.layout.attention_mask(steps).to(device)
        return self._masks[key]

    def _text_token(self, text: torch.Tensor, has_text: torch.Tensor) -> torch.Tensor:
        """(B, 384), (B,) bool -> (B, d): the projected embedding, or the null token where there is no
        text (or always, in the no_text ablation, so the text input cannot reach the output)."""
        null = self.null_text.expand(text.shape[0], -1)
        if not self.config.use_text:
            return null
        return torch.where(has_text[:, None], self.text_proj(text), null)

    def forward(
        self,
        static: torch.Tensor,
        wrist: torch.Tensor,
        states: torch.Tensor,
        goal: torch.Tensor,
        text: torch.Tensor,
        has_text: torch.Tensor,
        actions: torch.Tensor | None = None,
        action_mask: torch.Tensor | None = None,
        latent_noise: torch.Tensor | None = None,
        decode_future: bool = False,
        keypose: torch.Tensor | None = None,
        locate: torch.Tensor | None = None,
        command: torch.Tensor | None = None,
        locate_shift: torch.Tensor | None = None,
    ) -> PolicyOutput:
        """static, wrist (B, T, 3, S, S) uint8; states (B, T, 15) raw; goal (B, 3, S, S) uint8 (with a
        backbone: their features (B, T, C, m, m) and (B, C, m, m) instead, ``grmg.policy.features``);
        text (B, 384) pooled embeddings; has_text (B,) bool; actions (B, T, k, 7) env actions and
        action_mask (B, T, k) only in training (they feed the cVAE encoder); latent_noise (B, T, latent)
        optionally the cVAE's standard-normal draws; keypose (B, T, 3) the world-frame keypose the action
        head is conditioned on (``keypose_input`` configs; None: the model's own estimate); locate
        (B, T, C, m, m) the static camera's ``locate`` features, which a config with a locator needs, and
        command (B, T) optionally its steps' gripper commands and locate_shift (B, 2) how far a training
        copy's frames were shifted (``grmg.policy.locator``). Given a keypose and no locate features,
        the locator is not run (an agent's latched steps: its estimate would go unused)."""
        cfg, (b, t) = self.config, static.shape[:2]
        if t > cfg.history:
            raise ValueError(f"history of {t} steps is longer than the model's h={cfg.history}")
        static_tok, wrist_tok, goal_tok = self._image_tokens(static, wrist, goal, text, has_text)
        per_step = [
            self._text_token(text, has_text)[:, None, None].expand(-1, t, 1, -1),
            self.state_proj(state_features(states, cfg))[:, :, None],
            static_tok,
            wrist_tok,
            static_tok.new_zeros(b, t, self.layout.per_step - self.layout.index("act").start, cfg.d_model),
        ]
        x = (torch.cat(per_step, 2) + self.slot_emb + self.step_emb[:t]).flatten(1, 2)
        if cfg.use_goal_image:
            x = torch.cat([goal_tok + self.goal_emb, x], 1)
        h = self.trunk(x, self.mask(t, x.device))[:, self.layout.goal_tokens :].unflatten(1, (t, -1))
        located = None
        if self.locator is not None and locate is not None:
            located = self.locator(locate, text, has_text, states, command, locate_shift)
        elif self.locator is not None and keypose is None:
            raise ValueError("a policy with a locator needs the static camera's locate features or a keypose")
        return self._heads(h, states, actions, action_mask, latent_noise, decode_future, keypose, located)

    def _image_tokens(self, static, wrist, goal, text, has_text):
        """(B, T, R, d) static and wrist tokens and (B, R, d) goal tokens."""
        cfg = self.config
        if cfg.backbone:
            feats = lambda x, role: self.images(x, role, text, has_text)  # noqa: E731
            return feats(static, "static"), feats(wrist, "wrist"), feats(goal, "goal")
        t = static.shape[1]
        static_goal = torch.cat([static, goal[:, None]], 1)  # one shift for both: they stay aligned
        if self.training and cfg.shift_augment:
            static_goal, wrist = random_shift(static_goal, cfg.shift_augment), random_shift(wrist, cfg.shift_augment)
        tokens = self.images(static_goal, "static")  # the goal is a static-camera frame
        return tokens[:, :t], self.images(wrist, "wrist"), tokens[:, t]

    def _heads(
        self, h, states, actions, action_mask, latent_noise, decode_future: bool, keypose, located
    ) -> PolicyOutput:
        """The read-outs; ``located`` is the locator's output, or None for the keypose head's estimate."""
        b, t = h.shape[:2]
        act_token = h[:, :, self.layout.index("act").start]
        estimate = None if located is None else located.estimate
        if self.keypose_head is not None:
            estimate = self.keypose_head(act_token)
        if self.keypose_in is not None:
            if keypose is None:  # its own estimate, as a fixed input: the head learns only from its target
                assert estimate is not None
                keypose = keypose_estimate(estimate.detach(), states, self.config)
            act_token = act_token + self.keypose_in(keypose_offset(keypose, states, self.config))
        act = act_token.flatten(0, 1)
        chunk = valid = None
        if actions is not None:
            assert action_mask is not None
            chunk = torch.cat([normalise_arm(actions, self.config), 2 * actions[..., 6:] - 1], -1).flatten(0, 1)
            valid = action_mask.flatten(0, 1)
        noise = None if latent_noise is None else latent_noise.flatten(0, 1)
        arm, grip, mu, logvar = self.action_head(act, chunk, valid, noise)
        unflat = lambda v: None if v is None else v.unflatten(0, (b, t))  # noqa: E731
        future = None
        if decode_future:
            frames = self.future_head(h[:, :, self.layout.index("obs")].flatten(0, 1))
            future = {cam: unflat(v) for cam, v in frames.items()}
        return PolicyOutput(
            arm=unflat(arm),
            gripper_logit=unflat(grip),
            progress=self.progress_head(h[:, :, self.layout.index("prog").start]),
            mu=unflat(mu),
            logvar=unflat(logvar),
            future=future,
            keypose=estimate,
            located=located,
        )
