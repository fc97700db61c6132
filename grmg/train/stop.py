"""Stopping a training run on Ctrl+C or SIGTERM without losing the steps since its last checkpoint.

A goal generator on two CPU cores checkpoints every 250 steps, about a quarter of an hour: killing it
the plain way (Ctrl+C raises KeyboardInterrupt wherever Python is, SIGTERM ends the process at once)
throws that work away, and an interrupt inside ``optimizer.step`` would leave the weights half
updated. While the loop runs, ``StopSignals`` turns SIGINT and SIGTERM into a request that the loop
reads between steps: it finishes the step, writes a checkpoint at it and raises ``TrainingStopped``,
and ``--resume`` continues from exactly there (the data order and every random draw are functions of
the seed and the step, ``grmg.train.sampler``). A second Ctrl+C quits at once, as a user pressing it
twice means; another SIGTERM changes nothing (a supervisor that forwards the terminal's SIGINT as
SIGTERM would otherwise cut the checkpoint short). SIGKILL cannot be caught: a run killed so resumes
from its last periodic checkpoint.
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class TrainingStopped(Exception):
    """A run that stopped on a signal after checkpointing the step it had reached."""

    def __init__(self, signum: int, step: int, steps: int, checkpoint: Path | None) -> None:
        self.signum, self.step, self.steps, self.checkpoint = signum, step, steps, checkpoint
        where = f"; checkpoint {checkpoint}" if checkpoint else ""
        super().__init__(f"stopped by {signal.Signals(signum).name} at step {step} of {steps}{where}")

    @property
    def exit_code(self) -> int:
        """The shell's code for a process ended by the signal (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum


class StopSignals:
    """While entered (in the main thread; elsewhere it does nothing, as only the main thread gets
    signals), SIGINT and SIGTERM set ``requested`` instead of interrupting; the previous handlers
    come back on exit."""

    def __init__(self) -> None:
        self.requested: int | None = None  # the first stop signal's number
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in STOP_SIGNALS}
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested is None:
            self.requested = signum
        elif signum == signal.SIGINT:
            raise KeyboardInterrupt("a second Ctrl+C: stopping without a checkpoint")
