"""The goal generator sampling settings the speed and quality benchmarks compare, and how to load one.

A setting is a sampler, a step count, a timestep spacing and the two guidance scales; its cost is
``steps`` denoiser evaluations, each one batched forward over the conditionings its guidance needs
(1 at guidance 1.0 / 1.0, else 2 or 3). The baseline is the setting shipped before few-step sampling:
10 DDIM steps at diffusers' default ("leading") spacing, guidance 7.5 / 2.5.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from grmg.goalgen import GoalGenerator
from grmg.goalgen.sampling import GoalSampler
from grmg.pretrained import resolve

GUIDANCE = ((1.0, 1.0), (1.5, 1.0), (1.5, 1.2), (3.0, 1.5), (7.5, 2.5))  # (text, image)


@dataclass(frozen=True)
class Setting:
    sampler: str
    sample_steps: int
    timestep_spacing: str | None
    text_guidance: float
    image_guidance: float

    @property
    def name(self) -> str:
        spacing = self.timestep_spacing or "default"
        return f"{self.sampler}-{spacing} x{self.sample_steps} @ {self.text_guidance:g}/{self.image_guidance:g}"

    def load(self, goalgen: str, device: str = "cpu") -> GoalGenerator:
        return GoalGenerator.from_checkpoint(resolve(goalgen, "goalgen"), device=device, **asdict(self))

    def to_json(self) -> dict:
        return asdict(self) | {"name": self.name}


BASELINE = Setting("ddim", 10, None, 7.5, 2.5)


def few_step_settings(steps: tuple[int, ...] = (1, 2, 3, 4)) -> list[Setting]:
    """DDIM and DPM-Solver++ (2M), both starting at the last timestep, at every step count and guidance.
    Below three steps the two are the same computation (DPM-Solver++ takes a first-order, i.e. DDIM,
    step first and, with diffusers' ``lower_order_final``, last): DDIM only there."""
    out = []
    for text, image in GUIDANCE:
        for n in steps:
            out.append(Setting("ddim", n, "trailing", text, image))
            if n > 2:
                out.append(Setting("dpm", n, "trailing", text, image))
    return out


def forwards_per_goal(generator: GoalGenerator) -> tuple[int, int]:
    """(denoiser evaluations, conditionings in each one's batch) of one goal."""
    return generator.config.sample_steps, len(GoalSampler(generator.model).branches())
