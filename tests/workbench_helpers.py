"""Shared by the workbench tests: a started workbench on a free port and waiting for a condition."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from wsclient import ScriptedTab

from workbench.app import Workbench
from workbench.config import WorkbenchConfig


def wait_for(condition: Callable[[], object], what: str, timeout_s: float = 20.0) -> None:
    """Poll until ``condition()`` is true; fail naming ``what`` after ``timeout_s`` (a bound on
    waiting for the server's threads, not a speed requirement)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def start_workbench(folder: Path, seed: int = 5, **config: object) -> Workbench:
    return Workbench(WorkbenchConfig(recordings=folder, port=0, seed=seed, **config)).start()  # type: ignore[arg-type]


@contextmanager
def running_workbench(folder: Path, **config: object) -> Iterator[Workbench]:
    bench = start_workbench(folder, **config)  # type: ignore[arg-type]
    try:
        yield bench
    finally:
        bench.stop()


@contextmanager
def controlling_tab(bench: Workbench) -> Iterator[ScriptedTab]:
    """A scripted tab that is the first to connect, so it holds control."""
    tab = ScriptedTab(bench.server, keep_messages=True)
    try:
        wait_for(lambda: bench.arbiter.holder == tab.client_id, "the first tab to get control")
        yield tab
    finally:
        tab.close()
