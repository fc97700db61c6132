"""Goal generator configurations: one code path, three sizes.

``tiny`` exists for tests (trains in seconds), ``cpu`` is sized to learn useful 64x64 goal images on
two CPU cores in about an hour, ``gpu`` is the same model wider and at 128x128. The diffusion
model works in pixel space: no pretrained VAE can be downloaded here, and at 64-128 px a UNet on
pixels is cheaper than training an autoencoder first.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace

from grmg.jsonconfig import JsonConfig

TIMESTEP_SPACINGS = ("leading", "linspace", "trailing")


@dataclass(frozen=True)
class GoalGenConfig(JsonConfig):
    image_size: int = 64
    block_out_channels: tuple[int, ...] = (32, 64, 96, 128)
    # Which resolutions get self- and cross-attention (the mid block always has both). Only the 8x8 level
    # by default: attention at 16x16 as well made a CPU forward pass 1.7x slower (184 vs 110 ms, batch 3).
    attention_levels: tuple[int, ...] = (3,)
    layers_per_block: int = 1
    attention_head_dim: int = 16
    norm_num_groups: int = 8
    text_dim: int = 384  # all-MiniLM-L6-v2 token embeddings
    # Diffusion (docs/architecture.md, "Goal generator"): DDPM training, a fast multistep sampler at inference.
    train_timesteps: int = 1000
    # What is diffused and what the UNet outputs. "image": the goal itself, "change": (goal - current) / 2,
    # which is zero wherever the scene does not move in the N steps, so a model that has learnt nothing yet
    # already returns the current frame instead of noise. "epsilon" predicts the noise, "sample" the clean
    # target directly (with few sampler steps this avoids amplifying the noise estimate's error). The
    # field defaults are the original parameterisation so that older checkpoints load unchanged; the named
    # configs below use the measured better one (benchmarks/results/goalgen_cpu_quality.md).
    target: str = "image"
    prediction: str = "epsilon"
    beta_schedule: str = "squaredcos_cap_v2"
    # "ddim" (x0 clipped to the image range at every step) or "dpm" (DPM-Solver++ with dynamic
    # thresholding). Unclipped, an epsilon-predicting pixel model's x0 estimate at the first,
    # near-pure-noise step is divided by sqrt(alpha_bar) ~ 0 and saturates: on a 250-step cpu
    # checkpoint unclipped DPM-Solver gave PSNR 6.9 dB, clipped DDIM 15.3 dB on the same samples.
    sampler: str = "ddim"
    # Denoiser evaluations per goal (one batched forward each, whatever the guidance): the closed loop
    # pays this per regenerated goal.
    sample_steps: int = 10
    # Where the steps sit on the 1000 training timesteps (diffusers' names). "trailing" starts at the
    # last timestep, where the initial noise really is pure noise; DDIM's "leading" starts at 1000 -
    # 1000 / steps and, at one step, evaluates the pure noise at timestep 0. None: each scheduler's own
    # default (DDIM "leading", DPM-Solver++ "linspace"), what checkpoints written before this field use.
    timestep_spacing: str | None = None
    # Guidance 1.0 / 1.0 is the plain conditional model: one forward per step instead of three.
    text_guidance: float = 7.5
    image_guidance: float = 2.5
    # Classifier-free dropout, as InstructPix2Pix: text only, image only, both.
    drop_text: float = 0.05
    drop_image: float = 0.05
    drop_both: float = 0.05
    use_progress: bool = True  # False: the paper's "w/o progress" ablation (bare instruction as prompt)
    goal_offset: tuple[int, int] = (7, 7)  # target = frame N ahead at 10 Hz (paper: 20-22 at 30 Hz)
    # Share of each training batch whose diffusion timestep is one that the configured sampler
    # evaluates (the rest uniform over all train_timesteps). The one-step sampler only ever asks the
    # model at the last timestep, which uniform DDPM training visits once in a thousand samples; like
    # diffusers' timestep-bias training options, this spends training where inference happens.
    sampler_timestep_share: float = 0.0
    # Motion: 0 conditions on the current frame alone (the paper's input); N > 0 also on the static
    # frame N steps before it. One frame cannot say which way or how fast the arm moves (a hand going
    # down to a block looks like one coming up from it), so the mean goal a one-step sampler returns
    # blurs over both; two frames tell them apart. Where no frame is that far back (an episode's or a
    # subtask's first steps) the earliest one stands in, in training and in closed loop alike.
    past_offset: int = 0

    def __post_init__(self) -> None:
        if self.image_size % (2 ** (len(self.block_out_channels) - 1)):
            raise ValueError(f"image_size {self.image_size} must be divisible by 2^(levels-1)")
        if any(not 0 <= lvl < len(self.block_out_channels) for lvl in self.attention_levels):
            raise ValueError(f"attention_levels {self.attention_levels} out of range")
        if self.sampler not in ("dpm", "ddim"):
            raise ValueError(f"sampler must be 'dpm' or 'ddim'; got {self.sampler!r}")
        if self.sample_steps < 1:
            raise ValueError(f"sample_steps must be at least 1; got {self.sample_steps}")
        if self.timestep_spacing not in (None, *TIMESTEP_SPACINGS):
            raise ValueError(
                f"timestep_spacing must be one of {TIMESTEP_SPACINGS} or null; got {self.timestep_spacing!r}"
            )
        if self.target not in ("image", "change"):
            raise ValueError(f"target must be 'image' or 'change'; got {self.target!r}")
        if self.prediction not in ("epsilon", "sample"):
            raise ValueError(f"prediction must be 'epsilon' or 'sample'; got {self.prediction!r}")
        if not 0.0 <= self.sampler_timestep_share <= 1.0:
            raise ValueError(f"sampler_timestep_share must be in [0, 1]; got {self.sampler_timestep_share}")
        if self.past_offset < 0:
            raise ValueError(f"past_offset must be at least 0; got {self.past_offset}")
        if self.drop_text + self.drop_image + self.drop_both > 1:
            raise ValueError("classifier-free dropout probabilities sum to more than 1")

    @classmethod
    def from_json(cls, data: dict, source: str = "goal generator config") -> GoalGenConfig:
        """JSON has no tuples: the channel and level lists come back as the tuples the fields hold."""
        return super().from_json({k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}, source)

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=1)


# The named configs' parameterisation and sampling: the clean change predicted directly, and one DDIM
# step from pure noise without guidance (one forward), which returns the model's estimate of the mean
# goal. On fresh episodes of the held-out variant D one step scored best on the changed region of every
# setting of 1-4 steps tried; guidance 1.5 on the text gained 0.07 dB there for a second forward, so
# the shipped setting is 1 / 1, at ~1/25 of the cost of 10 steps at 7.5 / 2.5
# (benchmarks/results/goalgen_sampling_quality_D.md, goalgen_sampling_speed.md).
_NAMED = {
    "target": "change",
    "prediction": "sample",
    "sample_steps": 1,
    "timestep_spacing": "trailing",
    "text_guidance": 1.0,
    "image_guidance": 1.0,
}
CONFIGS: dict[str, GoalGenConfig] = {
    "tiny": GoalGenConfig(
        image_size=16, block_out_channels=(16, 32), attention_levels=(1,), attention_head_dim=8, **_NAMED
    ),
    "cpu": GoalGenConfig(**_NAMED),
    "gpu": GoalGenConfig(
        image_size=128,
        block_out_channels=(64, 128, 256, 256),
        attention_levels=(1, 2, 3),
        layers_per_block=2,
        attention_head_dim=32,
        norm_num_groups=32,
        **_NAMED,
    ),
}


def get_config(name: str, **overrides: object) -> GoalGenConfig:
    if name not in CONFIGS:
        raise ValueError(f"unknown goal generator config {name!r}; choose from {sorted(CONFIGS)}")
    return replace(CONFIGS[name], **overrides)
