"""SIGTERM means what Ctrl+C means: stop, cleaning up on the way out.

``systemd stop``, ``docker stop``, ``timeout`` and a closing terminal session send SIGTERM, whose
default action kills Python at once: no ``finally``, no ``atexit``. A workbench mid-recording would
leave a ``.mcap.partial`` instead of saving the episode as interrupted, and a served Rerun viewer
(its own process group, so that it can be stopped as a whole) would outlive us. The commands that
run a server or write files call ``sigterm_as_interrupt`` first; from then on SIGTERM raises
``KeyboardInterrupt`` in the main thread, so the one shutdown path they already have for Ctrl+C
runs for both.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def sigterm_as_interrupt() -> None:
    """Make SIGTERM raise KeyboardInterrupt in the main thread (a no-op when called elsewhere: only
    the main thread may set signal handlers, and only it receives them)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)
