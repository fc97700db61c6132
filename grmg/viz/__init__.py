"""Rerun logging and the default blueprint: closed-loop rollouts and recorded episodes in one layout
(cameras and the goal image side by side, progress and actions below, the EE path in 3D, events).

``StepLogger`` logs one control step; ``RolloutRecorder`` follows an agent through chains
(``grmg rollout``, ``grmg eval --rerun``); ``log_episode`` replays a recorded episode (``grmg viz``);
``grmg.viz.sinks`` saves to .rrd or serves a local web viewer.
"""

from grmg.viz.blueprint import default_blueprint
from grmg.viz.episode import log_episode
from grmg.viz.logger import StepLogger
from grmg.viz.recorder import EvalRecorder, RolloutRecorder

__all__ = ["EvalRecorder", "RolloutRecorder", "StepLogger", "default_blueprint", "log_episode"]
