"""Images -> a few tokens: a small ViT shared by both cameras and the goal, then a perceiver resampler.

No pretrained image model exists offline (docs/architecture.md, "Design decisions"), so
the encoder is trained with the policy. One network serves every image so the static camera, the
wrist camera and the goal share what they learn; a learned camera embedding added to the patch
tokens tells it which camera it is looking at (the goal is a static-camera frame). The resampler's
R learned latents read the patch tokens (and each other), so the trunk sees R tokens per image
instead of (S/patch)^2, which keeps the sequence of h steps short.

Pixels arrive as uint8 and are normalised here, so no caller can forget or double the scaling.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from grmg.policy.config import PolicyConfig
from grmg.policy.layers import Resampled, Stack

CAMERA_IDS = {"static": 0, "wrist": 1}
PIXEL_MEAN, PIXEL_STD = 0.5, 0.25  # maps [0, 1] to about [-2, 2]; the sim's images are mid-grey on average


def normalise_pixels(images: torch.Tensor) -> torch.Tensor:
    if images.dtype != torch.uint8:
        raise TypeError(f"images must be uint8 (0-255), got {images.dtype}")
    return (images.float() / 255.0 - PIXEL_MEAN) / PIXEL_STD


def random_shift(images: torch.Tensor, pad: int) -> torch.Tensor:
    """(B, N, C, S, S) images shifted by up to ``pad`` pixels (edge-replicated), one shift per batch
    row shared by its N images: a window's frames and its goal stay aligned with each other, so the
    motion between them is untouched while the absolute position the policy sees jitters (DrQ)."""
    b, n, c, s, _ = images.shape
    padded = F.pad(images.reshape(b, n * c, s, s).float(), (pad,) * 4, mode="replicate").to(images.dtype)
    dy, dx = torch.randint(0, 2 * pad + 1, (2, b, 1), device=images.device)
    rows = (torch.arange(s, device=images.device) + dy)[:, :, None]  # (B, S, 1)
    cols = (torch.arange(s, device=images.device) + dx)[:, None, :]  # (B, 1, S)
    out = padded[torch.arange(b, device=images.device)[:, None, None], :, rows, cols]  # (B, S, S, N*C)
    return out.permute(0, 3, 1, 2).reshape(b, n, c, s, s)


class ImageEncoder(Resampled):
    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        d, patches = config.enc_dim, (config.image_size // config.patch) ** 2
        self.patch_embed = nn.Conv2d(3, d, config.patch, stride=config.patch)
        self.pos = nn.Parameter(torch.randn(1, patches, d) * 0.02)
        self.camera = nn.Parameter(torch.randn(len(CAMERA_IDS), d) * 0.02)
        self.vit = Stack(config.enc_layers, d, config.enc_heads, config.mlp_ratio, config.dropout)
        c = config
        self.build_resampler(c.enc_dim, c.enc_heads, c.resampler_tokens, c.resampler_layers, c.d_model, c.mlp_ratio,
                             c.dropout)  # fmt: skip

    def forward(self, images: torch.Tensor, camera: str) -> torch.Tensor:
        """(..., 3, S, S) uint8 images of one camera -> (..., R, d_model) tokens."""
        lead = images.shape[:-3]
        x = self.patch_embed(normalise_pixels(images.reshape(-1, *images.shape[-3:])))
        x = x.flatten(2).transpose(1, 2) + self.pos + self.camera[CAMERA_IDS[camera]]
        return self.resample(self.vit(x)).reshape(*lead, -1, self.proj.out_features)
