"""Instructions -> the policy's text input: pooled sentence embeddings and a "has text" flag.

Shared by training (the batch collate) and inference (``Policy.act``), so both treat the empty
instruction the same way: it is not encoded at all, its row is zeros and flagged False, and the
model puts its learned null token there (``PolicyModel._text_token``). That is how pretraining uses
``no_text`` episodes (docs/architecture.md, "Partial annotation": the empty string is their text) and how an
unlabelled instruction at inference reaches the model.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import torch

from grmg.text import EMBED_DIM


class _Encoded(Protocol):
    pooled: torch.Tensor


class SentenceEncoder(Protocol):
    """What ``grmg.text.TextEncoder`` provides (the frozen MiniLM)."""

    def encode(self, prompts: Sequence[str]) -> _Encoded: ...


def embed_instructions(instructions: Sequence[str], encoder: SentenceEncoder) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 384) float32 pooled embeddings (zeros where empty) and (B,) bool has-text flags, on CPU."""
    has_text = torch.tensor([bool(s.strip()) for s in instructions], dtype=torch.bool)
    pooled = torch.zeros(len(instructions), EMBED_DIM)
    texts = [s.strip() for s in instructions if s.strip()]
    if texts:
        pooled[has_text] = encoder.encode(texts).pooled.float().cpu()
    return pooled, has_text


def default_encoder() -> SentenceEncoder:
    """The process-wide frozen MiniLM on the CPU (the text encoder is small; its outputs are cached)."""
    from grmg.text import get_text_encoder

    return get_text_encoder("cpu")
