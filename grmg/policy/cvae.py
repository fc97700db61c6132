"""The action-chunk head: a conditional VAE in the style of ACT (Zhao et al. 2023).

Demonstrations are multi-modal (the expert's speeds, pauses and approach heights vary), and a plain
regression averages the modes. In training an encoder reads the true chunk together with the
step's [ACT] feature and proposes a posterior ``N(mu, sigma^2)`` over a latent z; the decoder maps
(feature, z) to the chunk, and a KL term pulls the posterior towards N(0, I). At inference there is
no chunk to encode and z = 0, the prior's mean, which gives one deterministic chunk.

Why the KL collapses (to ~3e-7 nats, benchmarks/results/policy_kl_play.md) on the scripted expert's data,
and why that is expected rather than a bug: z earns its KL only by predicting what the [ACT] feature
cannot. The expert is a deterministic controller of the scene state, and what varies between its
episodes (speed, approach height) is visible in the h observed steps, so the chunk is almost a
function of the feature; the decoder reaches the same reconstruction with z ignored, and the
optimum of "reconstruction + KL" is then the posterior equal to the prior, KL = 0 (posterior
collapse is the correct answer for a unimodal p(chunk | observation)). The scales make it stronger
still: the arm term is a SmoothL1 mean of order 0.01-0.1 in scaled units, while one bit in z costs
ln 2 = 0.69 nats of KL at weight 1, so even a real two-way choice pays off only if knowing it cuts
the arm loss by more than 0.69, ten or more times the whole loss. Only data whose next actions are
ambiguous given the observation by a large margin (teleop with several ways to do a task) could
keep the KL up, and at these weights not even play data does (benchmarks/results/policy_kl_play.md:
KL ~2e-7 on play as on expert data; with w_kl = 0.01 it rises to ~1e-2 nats, 50% more on play). The
head acts as a deterministic chunk regressor, which is also what inference (z = 0) uses.

Both sides are small transformers over a handful of tokens:
encoder ``[CLS, feature, a_1..a_k]`` (padded chunk entries masked out) -> CLS -> (mu, logvar);
decoder ``[z, feature, q_1..q_k]`` -> the k query outputs -> arm (6) and gripper logit (1).
"""

from __future__ import annotations

import torch
from torch import nn

from grmg.policy.config import PolicyConfig
from grmg.policy.layers import Stack

ACTION_IN = 7  # scaled arm 6 + gripper as +-1


def kl_to_standard_normal(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, exp(logvar)) || N(0, I)) summed over the last dimension."""
    return 0.5 * (mu.square() + logvar.exp() - 1.0 - logvar).sum(-1)


def _tokens(*parts: torch.Tensor) -> torch.Tensor:
    return torch.cat([p if p.dim() == 3 else p[:, None] for p in parts], 1)


class ActionCVAE(nn.Module):
    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        d, k = config.cvae_dim, config.chunk
        self.latent = config.latent
        self.feature = nn.Linear(config.d_model, d)
        self.action_in = nn.Linear(ACTION_IN, d)
        self.cls = nn.Parameter(torch.randn(1, 1, d) * 0.02)
        self.enc_pos = nn.Parameter(torch.randn(1, k + 2, d) * 0.02)
        self.encoder = Stack(config.cvae_layers, d, config.aux_heads, config.mlp_ratio, config.dropout)
        self.stats = nn.Linear(d, 2 * config.latent)
        nn.init.zeros_(self.stats.weight)  # the posterior starts as the prior (KL = 0), so the first
        nn.init.zeros_(self.stats.bias)  # steps' clipped gradients go to the actions, not to a KL spike
        self.z_in = nn.Linear(config.latent, d)
        self.queries = nn.Parameter(torch.randn(1, k, d) * 0.02)
        self.dec_pos = nn.Parameter(torch.randn(1, k + 2, d) * 0.02)
        self.decoder = Stack(config.cvae_layers, d, config.aux_heads, config.mlp_ratio, config.dropout)
        self.arm = nn.Linear(d, 6)
        self.gripper = nn.Linear(d, 1)

    def encode(self, feature: torch.Tensor, chunk: torch.Tensor, valid: torch.Tensor):
        """feature (N, d_model), chunk (N, k, 7) scaled targets, valid (N, k) -> mu, logvar (N, latent)."""
        n = feature.shape[0]
        x = _tokens(self.cls.expand(n, -1, -1), self.feature(feature), self.action_in(chunk)) + self.enc_pos
        keys = torch.cat([torch.ones(n, 2, dtype=torch.bool, device=valid.device), valid], 1)
        h = self.encoder(x, keys[:, None, None, :])
        mu, logvar = self.stats(h[:, 0]).chunk(2, -1)
        return mu, logvar

    def decode(self, feature: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """feature (N, d_model), z (N, latent) -> arm (N, k, 6) scaled, gripper logits (N, k)."""
        n = feature.shape[0]
        x = _tokens(self.z_in(z), self.feature(feature), self.queries.expand(n, -1, -1)) + self.dec_pos
        h = self.decoder(x)[:, 2:]
        return self.arm(h), self.gripper(h).squeeze(-1)

    def forward(
        self,
        feature: torch.Tensor,
        chunk: torch.Tensor | None = None,
        valid: torch.Tensor | None = None,
        noise: torch.Tensor | None = None,
    ):
        """In training (a true chunk given): z drawn from the posterior by reparameterisation, with
        ``noise`` (N, latent) as its standard-normal draw when given (the dataset's per-sample draw,
        which keeps a DDP run equal to one process), else a fresh one. Otherwise
        z = 0, the inference path, even when a chunk is given: then the posterior statistics are still
        returned, so a validation loss measures the actions inference would take plus the KL."""
        mu = logvar = None
        if chunk is not None:
            assert valid is not None
            mu, logvar = self.encode(feature, chunk, valid)
        if self.training and mu is not None and logvar is not None:
            eps = torch.randn_like(mu) if noise is None else noise.to(mu.dtype)
            z = mu + eps * (0.5 * logvar).exp()
        else:
            z = feature.new_zeros(feature.shape[0], self.latent)
        return (*self.decode(feature, z), mu, logvar)
