"""The public call: ``Policy.act(history, instruction, goal) -> (action chunk, progress)``.

A closed-loop agent keeps the observations since its subtask started (at most h of them: the
history grows from 1 to h, then slides) and calls ``act`` every control step; it executes only the
chunk's first action and re-plans (docs/architecture.md, "Policy"). ``act`` runs the very forward pass training runs,
with T <= h steps: the causal mask makes the step-T outputs of a T-step forward identical to those
of a longer window's step T, so a short history at a subtask's start is not an out-of-distribution
input but exactly a prefix the model was trained on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from grmg.checkpoint import load_model_checkpoint
from grmg.episodes.channels import STORED_STATE_DIM
from grmg.images import resize_square
from grmg.policy.config import PolicyConfig
from grmg.policy.features import FrameFeatures
from grmg.policy.instructions import SentenceEncoder, default_encoder, embed_instructions
from grmg.policy.locator import opening_commands
from grmg.policy.model import PolicyModel, PolicyOutput
from grmg.policy.state import keypose_estimate, to_env_actions

TASK_NAME = "policy"  # the checkpoint's "task" field
KIND = "a policy one"  # how a refusal names what was expected


def _checked(name: str, frames: np.ndarray, single: bool = False) -> np.ndarray:
    """(T, H, W, 3) square uint8 frames (one (H, W, 3) frame with ``single``, returned as (1, H, W, 3));
    anything else is refused naming the argument."""
    frames = np.asarray(frames)
    want = 3 if single else 4
    if frames.ndim != want or frames.shape[-1] != 3 or frames.dtype != np.uint8 or frames.shape[-3] != frames.shape[-2]:
        shape = "(H, W, 3)" if single else "(T, H, W, 3)"
        raise ValueError(f"{name} must be square uint8 RGB of shape {shape}, got {frames.dtype} {frames.shape}")
    return frames[None] if single else frames


def _pixels(frames: np.ndarray, size: int) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, 3, S, S) tensor at the ViT's size."""
    resized = np.stack([resize_square(f, size) for f in frames])
    return torch.from_numpy(np.ascontiguousarray(resized.transpose(0, 3, 1, 2)))


class Policy:
    def __init__(self, model: PolicyModel, text_encoder: SentenceEncoder | None = None, device: str = "cpu"):
        self.model = model.to(device).eval()
        self.config: PolicyConfig = model.config
        self.device = torch.device(device)
        self._encoder = text_encoder
        self._text: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        self._features = FrameFeatures(self.config, self.device) if self.config.backbone else None
        # The keypose head's world-frame estimate at the latest step of the last ``act`` (None without a
        # head, or when a keypose given to a locator policy left its locator unrun): what an agent
        # latches to condition a ``keypose_input`` policy's later steps on.
        self.last_keypose: np.ndarray | None = None

    @classmethod
    def from_state(
        cls,
        model_config: dict,
        state_dict: dict[str, torch.Tensor],
        device: str = "cpu",
        text_encoder: SentenceEncoder | None = None,
        source: str = "policy checkpoint",
    ) -> Policy:
        """A policy from a checkpoint's "model" config and weights (e.g. ``grmg.checkpoint.load_checkpoint``'s)."""
        model = PolicyModel(PolicyConfig.from_json(model_config, source=source))
        try:
            model.load_state_dict(state_dict)
        except RuntimeError as e:
            raise ValueError(f"{source}: the weights do not fit its model config ({e})") from None
        return cls(model, text_encoder, device)

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu", text_encoder: SentenceEncoder | None = None) -> Policy:
        """A checkpoint folder, or a run folder (its newest checkpoint), exactly as
        ``GoalGenerator.from_checkpoint`` reads one: the EMA weights, never pickle. A checkpoint of
        another model (a goal generator's) is refused with its path and task."""
        saved, weights = load_model_checkpoint(path, TASK_NAME, KIND)
        return cls.from_state(saved["model"], weights, device, text_encoder, source=str(path))

    def _text_input(self, instruction: str) -> tuple[torch.Tensor, torch.Tensor]:
        if instruction not in self._text:
            if instruction.strip() and self._encoder is None:
                self._encoder = default_encoder()
            pooled, has = embed_instructions([instruction], self._encoder)  # type: ignore[arg-type]
            self._text[instruction] = (pooled.to(self.device), has.to(self.device))
        return self._text[instruction]

    @torch.no_grad()
    def act(
        self,
        static_hist: np.ndarray,
        wrist_hist: np.ndarray,
        states_hist: np.ndarray,
        instruction: str,
        goal: np.ndarray,
        keypose: np.ndarray | None = None,
        command: float | None = None,
    ) -> tuple[np.ndarray, float]:
        """static_hist, wrist_hist (T, H, W, 3) uint8 oldest first, states_hist (T, 15) raw states,
        goal (H, W, 3) uint8, 1 <= T <= h; keypose (3,) a world-frame keypose for a ``keypose_input``
        policy to go to (None: its own estimate of this step); command the gripper command (1 open, 0
        closed) the latest step continues, which a locator's estimate depends on (None, a task's
        first step: the command that step issues, found by a first pass). Returns the chunk (k, 7) for the latest
        step (env actions, gripper 1 = open / 0 = closed) and the predicted progress of the latest step."""
        cfg = self.config
        states = np.asarray(states_hist, dtype=np.float32)
        t = len(states)
        if states.ndim != 2 or states.shape[1] != STORED_STATE_DIM or not 1 <= t <= cfg.history:
            raise ValueError(
                f"states_hist must be (T, {STORED_STATE_DIM}) with 1 <= T <= {cfg.history}, got shape {states.shape}"
            )
        if not np.isfinite(states).all():
            raise ValueError("states_hist contains NaN or infinite values")
        static = _checked("static_hist", static_hist)
        wrist = _checked("wrist_hist", wrist_hist)
        if len(static) != t or len(wrist) != t:
            lengths = f"static_hist {len(static)}, wrist_hist {len(wrist)}, states_hist {t}"
            raise ValueError(f"the histories must have one length; got {lengths}")
        goal_frame = _checked("goal", goal, single=True)
        locate = None
        if self._features is not None:  # the backbone resizes each camera to its own size
            if cfg.locator_size and keypose is None:  # a keypose to go to leaves the locator's estimate unused
                locate = self._features("locate", static)[None].to(self.device)
            static, wrist = self._features("static", static)[None], self._features("wrist", wrist)[None]
            goal_in = self._features("goal", goal_frame)
        else:
            static, wrist = _pixels(static, cfg.image_size)[None], _pixels(wrist, cfg.image_size)[None]
            goal_in = _pixels(goal_frame, cfg.image_size)
        text, has_text = self._text_input(instruction)
        dev = self.device
        states_in = torch.from_numpy(states)[None].to(dev)
        keypose_in = None
        if keypose is not None:
            keypose = np.asarray(keypose, dtype=np.float32)
            if keypose.shape != (3,) or not np.isfinite(keypose).all():
                raise ValueError(f"keypose must be 3 finite world coordinates, got {keypose!r}")
            keypose_in = torch.from_numpy(keypose).to(dev).expand(1, t, 3)

        def forward(command: float | None) -> PolicyOutput:
            commands = None if command is None else torch.full((1, t), float(command), device=dev)
            return self.model(static.to(dev), wrist.to(dev), states_in, goal_in.to(dev), text, has_text,
                              keypose=keypose_in, locate=locate, command=commands)  # fmt: skip

        out = forward(command)
        if command is None and locate is not None:
            # The first step of a task continues no command: its phase is the one it issues. In
            # training the locator is told each step's own command, and a door or drawer task
            # closes the fingers at its first step, so the fingers' opening would pick the estimate
            # the locator was never trained to give there (and the agent latches it).
            # So the step runs again, told the command its first pass issues, unless that is the
            # command the fingers' opening already gave every step of the first pass.
            issued = bool(out.gripper_logit[0, -1, 0] > 0)
            if not bool((opening_commands(states_in, cfg) == issued).all()):
                out = forward(float(issued))
        self.last_keypose = None
        if out.keypose is not None:
            self.last_keypose = keypose_estimate(out.keypose[0, -1], states_in[0, -1], cfg).cpu().numpy()
        chunk = to_env_actions(out.arm[0, -1], out.gripper_logit[0, -1], cfg)
        return chunk.cpu().numpy(), float(out.progress[0, -1])
