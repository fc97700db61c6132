"""GR-MG's progress-guided goal image generator: config, diffusion model, training task, public call.

``GoalGenerator.from_checkpoint(path).generate(image, instruction, progress)`` is what the
closed-loop agent and the evaluation use; ``GoalGenTask`` plugs the model into ``grmg.train``.
"""

from grmg.goalgen.config import CONFIGS, GoalGenConfig, get_config
from grmg.goalgen.generator import GoalGenerator
from grmg.goalgen.model import GoalDiffusion

__all__ = ["CONFIGS", "GoalDiffusion", "GoalGenConfig", "GoalGenerator", "get_config"]
