"""Running a training task from a `grmg train ...` command: user errors become one-line exits."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from grmg.train import TrainConfig, TrainResult, TrainTask


def fit_or_exit(
    command: str, task: TrainTask, config: TrainConfig, out: str | Path, resume: bool, quiet: bool
) -> TrainResult:
    """Train ``task`` into run folder ``out``; a refused folder, missing data or bad setting exits with
    ``command: reason`` instead of a traceback, and Ctrl+C or SIGTERM with where the checkpoint of
    the step it stopped at is and the exit code of the signal (``grmg.train.stop``)."""
    from grmg.train import Trainer
    from grmg.train.stop import TrainingStopped

    try:
        return Trainer(task, config, out, progress=not quiet).fit(resume=resume)
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        raise SystemExit(f"{command}: {e}") from None
    except TrainingStopped as e:
        print(f"{command}: {e}; the same command with --resume continues from it", file=sys.stderr)
        raise SystemExit(e.exit_code) from None
