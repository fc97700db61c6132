"""Building GR-MG agents from checkpoints, once per process.

The evaluation harness asks ``make_agent(seed)`` for one agent per chain, so that each chain's
randomness depends on its seed alone. Loading a policy, a goal generator and the text encoder for
every chain would dominate a short chain, so the factory loads them on its first call and hands the
same models to every agent it makes. It pickles as its paths and settings only: a worker process
that receives it loads its own copy of the models (and sets its own torch thread count), which is
how ``grmg eval --workers N`` loads each model once per worker.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

from grmg.agents.grmg_agent import GRMGAgent, GRMGSettings, regeneration_interval


@dataclass
class GRMGAgentFactory:
    policy: str | Path  # checkpoint folder, run folder (its newest checkpoint) or "default" (grmg.pretrained)
    goalgen: str | Path | None  # the same; None only for a policy without a goal image input
    settings: GRMGSettings = field(default_factory=GRMGSettings)
    device: str = "cpu"
    torch_threads: int | None = 1  # per process; None leaves torch's default
    sampling: dict = field(default_factory=dict)  # goal generator sampler overrides (sampler, sample_steps, ...)
    name: ClassVar[str] = "grmg"
    # What worker processes import before forking (grmg.evaluation.parallel): the heavy part of loading.
    preload_modules: ClassVar[tuple[str, ...]] = ("torch", "grmg.goalgen.generator", "grmg.policy", "grmg.text")
    _models: tuple[Any, Any] | None = field(default=None, init=False, repr=False, compare=False)

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_models"} | {"_models": None}

    def models(self) -> tuple[Any, Any]:
        """(policy, goal generator or None), loaded on first use."""
        if self._models is None:
            import torch

            from grmg.goalgen import GoalGenerator
            from grmg.policy import Policy
            from grmg.pretrained import resolve

            if self.torch_threads is not None:
                torch.set_num_threads(self.torch_threads)
            policy = Policy.load(resolve(self.policy, "policy"), device=self.device)
            goalgen = None
            if policy.config.use_goal_image:
                if self.goalgen is None:
                    raise ValueError(f"{self.policy}: this policy takes a goal image; give a goal generator checkpoint")
                goalgen = GoalGenerator.from_checkpoint(
                    resolve(self.goalgen, "goalgen"), device=self.device, **self.sampling
                )
                regeneration_interval(self.settings, goalgen.config.goal_offset[0])  # fail before any chain runs
            self._models = (policy, goalgen)
        return self._models

    def __call__(self, seed: int) -> GRMGAgent:
        policy, goalgen = self.models()
        return GRMGAgent(policy, goalgen, replace(self.settings, seed=seed))

    def describe(self) -> dict:
        """The settings a report should carry: checkpoints, n, ensembling, what the models are."""
        policy, goalgen = self.models()
        agent = GRMGAgent(policy, goalgen, self.settings)
        pc = policy.config
        return {
            "policy": str(self.policy),
            "goalgen": str(self.goalgen) if goalgen is not None else None,
            "regenerate_every": agent.interval if agent.uses_goal else None,
            "goal_offset": agent.goal_offset or None,
            "goal_source": self.settings.goal_source,
            "temporal_ensemble": self.settings.temporal_ensemble,
            "ensemble_decay": self.settings.ensemble_decay if self.settings.temporal_ensemble else None,
            "sampler": goalgen.config.sampler if goalgen is not None else None,
            "sample_steps": goalgen.config.sample_steps if goalgen is not None else None,
            "guidance": [goalgen.config.text_guidance, goalgen.config.image_guidance] if goalgen is not None else None,
            "use_progress": goalgen.config.use_progress if goalgen is not None else None,
            "use_text": pc.use_text,
            "use_goal_image": pc.use_goal_image,
            "history": pc.history,
            "chunk": pc.chunk,
            "device": self.device,
            "torch_threads": self.torch_threads,
            "noise_seeds": "per goal image from (chain seed, subtask index, generation index)",
        }
