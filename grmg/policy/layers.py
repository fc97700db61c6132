"""The one transformer block every part of the policy is built from (trunk, image encoder, resampler,
cVAE, future decoder), so there is a single attention implementation to test and to speed up.

Pre-norm, as GPT-2: ``x + attn(norm(x))`` then ``x + mlp(norm(x))``. Masks are boolean with True
meaning "may attend", the convention of ``scaled_dot_product_attention``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None, mask: torch.Tensor | None = None):
        """x (B, L, D) attends to ``context`` (B, S, D) (itself when None); mask (L, S) or (B, 1, L, S)."""
        context = x if context is None else context
        b, n, d = x.shape
        split = lambda t: t.view(b, t.shape[1], self.heads, d // self.heads).transpose(1, 2)  # noqa: E731
        q = split(self.q(x))
        k, v = (split(t) for t in self.kv(context).chunk(2, -1))
        p = self.dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=p)
        return self.out(y.transpose(1, 2).reshape(b, n, d))


class Block(nn.Module):
    """Self-attention block; with ``cross=True`` the queries attend to ``[context; x]`` instead, which
    is the perceiver-resampler layer (Flamingo): latents read the patches and each other."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0, dropout: float = 0.0, cross: bool = False):
        super().__init__()
        self.cross = cross
        self.norm1 = nn.LayerNorm(dim)
        self.norm_ctx = nn.LayerNorm(dim) if cross else None
        self.attn = Attention(dim, heads, dropout)
        self.norm2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim), nn.Dropout(dropout))

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None, context: torch.Tensor | None = None):
        h = self.norm1(x)
        if self.cross:
            assert context is not None and self.norm_ctx is not None
            x = x + self.attn(h, torch.cat([self.norm_ctx(context), h], 1), mask)
        else:
            x = x + self.attn(h, None, mask)
        return x + self.mlp(self.norm2(x))


class Stack(nn.Module):
    """``n`` self-attention blocks sharing one mask, then a final norm."""

    def __init__(self, n: int, dim: int, heads: int, mlp_ratio: float = 4.0, dropout: float = 0.0) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(Block(dim, heads, mlp_ratio, dropout) for _ in range(n))
        self.norm = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        for block in self.blocks:
            x = block(x, mask)
        return self.norm(x)


class Resampled(nn.Module):
    """Base of the image encoders: R learned latents read the image's tokens through perceiver
    resampler blocks (Flamingo), then a norm and a projection to the trunk's width. Both encoders
    inherit it, so the resampler's parameters keep the same names (``latents``, ``resampler.*``,
    ``norm``, ``proj``) in every checkpoint. A subclass builds it last (``build_resampler``), so its
    parameters are drawn after the subclass's own, in the order they always were."""

    def build_resampler(self, dim: int, heads: int, tokens: int, layers: int, out_dim: int, mlp_ratio: float,
                        dropout: float) -> None:  # fmt: skip
        self.latents = nn.Parameter(torch.randn(1, tokens, dim) * 0.02)
        self.resampler = nn.ModuleList(Block(dim, heads, mlp_ratio, dropout, cross=True) for _ in range(layers))
        self.norm = nn.LayerNorm(dim)
        self.proj = nn.Linear(dim, out_dim)

    def resample(self, tokens: torch.Tensor, query_offset: torch.Tensor | None = None) -> torch.Tensor:
        """(N, L, dim) image tokens -> (N, R, out_dim); ``query_offset`` (N, 1, dim) shifts the latents."""
        queries = self.latents.expand(tokens.shape[0], -1, -1)
        if query_offset is not None:
            queries = queries + query_offset
        for block in self.resampler:
            queries = block(queries, context=tokens)
        return self.proj(self.norm(queries))
