"""GR-MG's progress-guided goal image generator: config, diffusion model, training task, public call.

``GoalGenerator.from_checkpoint(path).generate(image, instruction, progress)`` is what the
closed-loop agent and the evaluation use; ``GoalGenTask`` plugs the model into ``grmg.train``.

The names below load on first use (PEP 562, as ``grmg.train`` does), so that reading the torch-free
config (``grmg viz`` needs only the default goal offset N) does not import torch and diffusers.
"""

from grmg.lazy import lazy_exports

_EXPORTS = {
    "CONFIGS": "grmg.goalgen.config",
    "GoalGenConfig": "grmg.goalgen.config",
    "get_config": "grmg.goalgen.config",
    "GoalGenerator": "grmg.goalgen.generator",
    "GoalDiffusion": "grmg.goalgen.model",
}

__getattr__ = lazy_exports("grmg.goalgen", _EXPORTS)


__all__ = ["CONFIGS", "GoalDiffusion", "GoalGenConfig", "GoalGenerator", "get_config"]
