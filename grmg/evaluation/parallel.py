"""Evaluation jobs in parallel worker processes (``grmg eval --workers N``): whole chains, or single
tasks from one reset each.

Each worker builds one simulator and receives the job and the agent factory once (a learned agent's
factory then loads its models once in that worker), then runs items (seeds) one by one. Workers are
not forked from the caller, whose torch thread pool and OpenGL contexts would not survive a fork,
but from a clean fork server that has only imported the modules the factory names in
``preload_modules`` (torch, diffusers, the models): N workers then pay for one import of torch
instead of N at once, which on two cores took 25 s instead of 10 s. Results come back as they
finish; the caller orders them.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.runner import Agent

Item = TypeVar("Item")
# A job runs one item in a simulator with an agent factory; it must be picklable (a module-level
# function, or a functools.partial of one, holding the run's settings).
Job = Callable[[TabletopEnv, Callable[[int], Agent], Any], Any]

_worker: dict = {}  # this worker process's simulator, factory and job (set once by _init)


def _init(job: Job, make_agent: Callable[[int], Agent], config: EnvConfig) -> None:
    _worker.update(env=TabletopEnv(config), make_agent=make_agent, job=job)


def _run(item: Any) -> Any:
    return _worker["job"](_worker["env"], _worker["make_agent"], item)


def run_in_workers(
    job: Job, make_agent: Callable[[int], Agent], config: EnvConfig, items: list, workers: int
) -> Iterator[Any]:
    """Yield ``job(env, make_agent, item)`` for every item as soon as a worker finishes it."""
    context = multiprocessing.get_context("forkserver")
    # Only the first pool of a process starts the fork server; later preload lists are ignored (harmless).
    context.set_forkserver_preload([__name__, *getattr(make_agent, "preload_modules", ())])
    with ProcessPoolExecutor(min(workers, len(items)) or 1, context, _init, (job, make_agent, config)) as pool:
        futures = [pool.submit(_run, item) for item in items]
        for future in as_completed(futures):
            yield future.result()


def run_jobs(
    job: Job, make_agent: Callable[[int], Agent], config: EnvConfig, items: list, workers: int
) -> Iterator[Any]:
    """The same results in this process (``workers`` 1, in order) or in worker processes."""
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if workers > 1:
        yield from run_in_workers(job, make_agent, config, items, workers)
        return
    env = TabletopEnv(config)
    try:
        for item in items:
            yield job(env, make_agent, item)
    finally:
        env.close()
