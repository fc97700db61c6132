"""Training machinery shared by the goal generator and the policy (model-agnostic).

A model plugs in as a `TrainTask` (model config, model, dataset, loss, optional sample hook) and is
trained by `Trainer(task, TrainConfig(...), run_dir).fit(resume=...)`; inference code reads the result
with `load_checkpoint(run_dir_or_checkpoint)`. See grmg/train/trainer.py for the loop and
grmg/train/checkpoint.py for the folder format.
"""

from grmg.train.checkpoint import latest_checkpoint, load_checkpoint, save_model_checkpoint
from grmg.train.config import TrainConfig
from grmg.train.ema import EMA
from grmg.train.task import TrainTask, move_to
from grmg.train.trainer import Trainer, TrainResult

__all__ = [
    "EMA",
    "TrainConfig",
    "TrainResult",
    "TrainTask",
    "Trainer",
    "latest_checkpoint",
    "load_checkpoint",
    "move_to",
    "save_model_checkpoint",
]
