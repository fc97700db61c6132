"""GR-MG's multi-modal goal-conditioned policy (docs/architecture.md, "Policy"): a GPT-style causal transformer
over the goal image, the instruction, the robot state and both cameras, with a cVAE action-chunk
head, a progress head and a future-frame head.

``Policy.load(checkpoint).act(...)`` is the inference call; ``PolicyModel`` the network;
``policy_loss`` its training objective; ``CONFIGS`` the tiny / cpu / gpu sizes.
"""

from grmg.policy.config import CONFIGS, PolicyConfig, get_config
from grmg.policy.inference import Policy
from grmg.policy.losses import policy_loss
from grmg.policy.model import PolicyModel, PolicyOutput

__all__ = ["CONFIGS", "Policy", "PolicyConfig", "PolicyModel", "PolicyOutput", "get_config", "policy_loss"]
