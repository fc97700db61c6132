"""Training machinery shared by the goal generator and the policy (model-agnostic).

A model plugs in as a `TrainTask` (model config, model, dataset, loss, optional sample hook) and is
trained by `Trainer(task, TrainConfig(...), run_dir).fit(resume=...)`; inference code reads the result
with `grmg.checkpoint.load_checkpoint(run_dir_or_checkpoint)`. See grmg/train/trainer.py for the
loop and grmg/checkpoint.py for the folder format, which sits below this package.

The names below load on first use (PEP 562), so that importing a torch-free submodule such as
`grmg.train.flags` (the CLI does, to build its parser) does not import torch.
"""

from grmg.lazy import lazy_exports

_EXPORTS = {
    "EMA": "grmg.train.ema",
    "TrainConfig": "grmg.train.config",
    "TrainResult": "grmg.train.trainer",
    "TrainTask": "grmg.train.task",
    "Trainer": "grmg.train.trainer",
    "move_to": "grmg.train.task",
}

__getattr__ = lazy_exports("grmg.train", _EXPORTS)


__all__ = [
    "EMA",
    "TrainConfig",
    "TrainResult",
    "TrainTask",
    "Trainer",
    "move_to",
]
