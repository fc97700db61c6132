"""Chains in parallel worker processes (``grmg eval --workers N``).

Each worker builds one simulator and receives the agent factory once (a learned agent's factory then
loads its models once in that worker), then runs whole chains by seed. Workers are not forked from
the caller, whose torch thread pool and OpenGL contexts would not survive a fork, but from a clean
fork server that has only imported the modules the factory names in ``preload_modules`` (torch,
diffusers, the models): N workers then pay for one import of torch instead of N at once, which on
two cores took 25 s instead of 10 s. Results come back as they finish; the caller orders them by seed.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed

from grmg.evaluation.chain import ChainObserver, ChainResult, run_chain
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.runner import Agent

_worker: dict = {}  # this worker process's simulator and run settings (set once by _init)


def _init(
    make_agent: Callable[[int], Agent],
    config: EnvConfig,
    instructions: dict[str, str] | None,
    max_steps: int,
    observer: ChainObserver | None,
) -> None:
    _worker.update(
        env=TabletopEnv(config),
        make_agent=make_agent,
        instructions=instructions,
        max_steps=max_steps,
        observer=observer,
    )


def _run(seed: int) -> ChainResult:
    w = _worker
    return run_chain(w["env"], w["make_agent"](seed), seed, w["instructions"], w["max_steps"], w["observer"])


def run_chains_in_workers(
    make_agent: Callable[[int], Agent],
    config: EnvConfig,
    seeds: list[int],
    instructions: dict[str, str] | None,
    max_steps: int,
    observer: ChainObserver | None,
    workers: int,
) -> Iterator[ChainResult]:
    """Yield each chain's result as soon as a worker finishes it (in completion order)."""
    context = multiprocessing.get_context("forkserver")
    # Only the first pool of a process starts the fork server; later preload lists are ignored (harmless).
    context.set_forkserver_preload([__name__, *getattr(make_agent, "preload_modules", ())])
    initargs = (make_agent, config, instructions, max_steps, observer)
    with ProcessPoolExecutor(min(workers, len(seeds)) or 1, context, _init, initargs) as pool:
        futures = [pool.submit(_run, s) for s in seeds]
        for future in as_completed(futures):
            yield future.result()
