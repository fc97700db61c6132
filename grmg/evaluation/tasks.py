"""Single-task evaluation (``grmg eval --mode tasks``): every task alone from N feasible resets.

Chains mix everything: a chain's first task decides whether the others are tried at all, and most
chains start with the same few tasks. Here each task gets the same N attempts. Attempt ``r`` of a
task resets from seed ``seed + r`` and lets the scripted expert make the task feasible, unrecorded
(stacking before unstacking, opening the drawer before placing; ``grmg.sim.demos.prepare``); when
that seed cannot be made feasible, the attempt moves on to ``seed + r + RETRY_STRIDE * k``. Only
then does the agent, ``make_agent(that seed)``, get the instruction. Every agent therefore faces
the same start states, and an attempt's outcome depends on nothing but (task, seed), so
``--workers`` gives exactly the report of one process.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial

import numpy as np
from tqdm import tqdm

from grmg.evaluation.chains import agent_name, per_task_lines, run_settings, variant_config
from grmg.evaluation.parallel import run_jobs
from grmg.sim.demos import SetupFailed, prepare
from grmg.sim.env import EnvConfig, TabletopEnv
from grmg.sim.runner import DEFAULT_MAX_STEPS, Agent, run_subtask
from grmg.sim.tasks import TASKS, Task, get_task
from grmg.sim.variants import HELD_OUT_VARIANT

RETRY_STRIDE = 100_000  # seed offset between tries of one attempt whose setup is infeasible
RETRIES = 20


@dataclass
class TaskAttempt:
    task: str
    seed: int  # the reset the attempt ran from (after any retries)
    success: bool
    steps: int


def task_job(
    env: TabletopEnv,
    make_agent: Callable[[int], Agent],
    item: tuple[str, int],
    instructions: dict[str, str] | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> TaskAttempt:
    """One attempt at ``task`` from the first feasible seed of ``base, base + stride, ...``."""
    name, base = item
    task = get_task(name)
    seed = prepare_feasible(env, task, base)
    instruction = (instructions or {}).get(name, task.instructions[0])
    result = run_subtask(env, make_agent(seed), task, instruction, max_steps)
    return TaskAttempt(name, seed, result.success, result.steps)


def prepare_feasible(env: TabletopEnv, task: Task, base: int) -> int:
    """Reset and set up ``task`` from the first feasible seed of ``base, base + stride, ...``; that seed."""
    for k in range(RETRIES):
        seed = base + RETRY_STRIDE * k
        try:
            prepare(env, task, seed)  # the setup has the full budget, whatever the agent gets
        except SetupFailed:
            continue
        return seed
    raise RuntimeError(f"{task.name}: no feasible reset among seeds {base} + {RETRY_STRIDE} x 0..{RETRIES - 1}")


@dataclass
class TaskReport:
    agent: str
    variant: str
    resets: int
    per_task: dict[str, dict[str, float]]  # task -> attempts, successes, rate
    mean_task_success: float  # the mean of the per-task rates (every task weighs the same)
    settings: dict
    wall_s: float
    attempts: list[TaskAttempt] = field(default_factory=list)

    def to_json(self) -> dict:
        d = asdict(self)
        d["attempts"] = [asdict(a) for a in self.attempts]
        return d

    def table(self) -> str:
        rows = per_task_lines(self.per_task)
        return (
            f"single-task evaluation: agent={self.agent} variant={self.variant} resets per task={self.resets}\n"
            f"{rows}\nmean task success: {100 * self.mean_task_success:.1f}%\nwall time: {self.wall_s:.1f} s"
        )


def evaluate_tasks(
    make_agent: Callable[[int], Agent],
    variant: str = HELD_OUT_VARIANT,
    resets: int = 10,
    seed: int = 0,
    tasks: list[str] | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    instructions: dict[str, str] | None = None,
    env_config: EnvConfig | None = None,
    progress: bool = True,
    workers: int = 1,
) -> TaskReport:
    """Every task in ``tasks`` (default: all 20) from ``resets`` feasible resets each."""
    if resets < 1:
        raise ValueError(f"resets must be at least 1, got {resets}")
    names = list(tasks or TASKS)
    for name in names:
        get_task(name)  # a clear error for an unknown name before any simulation
    config = variant_config(variant, env_config)
    items = [(name, seed + r) for name in names for r in range(resets)]
    agent = agent_name(make_agent)
    started = time.perf_counter()
    job = partial(task_job, instructions=instructions, max_steps=max_steps)
    bar = tqdm(total=len(items), desc=f"tasks {agent} on {variant}", disable=not progress, unit="attempt")
    attempts: list[TaskAttempt] = []
    for attempt in run_jobs(job, make_agent, config, items, workers):
        attempts.append(attempt)
        bar.update()
        bar.set_postfix(success=f"{np.mean([a.success for a in attempts]):.2f}")
    bar.close()
    attempts.sort(key=lambda a: (names.index(a.task), a.seed))  # workers finish in any order
    per_task = {}
    for name in names:
        mine = [a for a in attempts if a.task == name]
        wins = sum(a.success for a in mine)
        per_task[name] = {"attempts": len(mine), "successes": wins, "rate": wins / len(mine)}
    mean = float(np.mean([v["rate"] for v in per_task.values()]))
    settings = run_settings(config, seed, max_steps, instructions, workers, names)
    return TaskReport(agent, variant, resets, per_task, mean, settings, time.perf_counter() - started, attempts)


def outcomes(report: dict) -> dict[str, str] | None:
    """A single-task report's attempts as one string a task, "1" for a success and "0" for a failure
    in the order of the attempts' resets: what `paired_difference` compares, few enough bytes for a
    committed table to keep beside its summary. None for a report that kept neither."""
    if "outcomes" in report:
        return report["outcomes"]
    if "attempts" not in report:
        return None
    out: dict[str, str] = {}
    for a in sorted(report["attempts"], key=lambda a: a["seed"]):
        out[a["task"]] = out.get(a["task"], "") + ("1" if a["success"] else "0")
    return out


def paired_difference(a: dict, b: dict, resamples: int = 10_000) -> dict | None:
    """Two single-task reports on the same resets, attempt by attempt: a's success minus b's in points,
    how many attempts only a or only b solved, and a 95% interval of the difference from `resamples`
    bootstrap resamples of the attempts (seeded, so a rerun writes the same table). Pairing by
    position is pairing by reset, since an attempt's reset depends on nothing but its task, variant,
    ``--seed`` and index; reports on other resets are refused. None where either report kept no
    per-attempt record."""
    wins = outcomes(a), outcomes(b)
    if wins[0] is None or wins[1] is None:
        return None
    where = [(r["variant"], r["settings"]["seed"], r["resets"]) for r in (a, b)]
    if where[0] != where[1]:
        raise ValueError(f"paired reports must share their resets (variant, seed, resets): {where[0]} != {where[1]}")
    shared = sorted(task for task in wins[0] if task in wins[1])  # by (task, reset): what the resamples index
    diffs = np.array([int(x) - int(y) for t in shared for x, y in zip(wins[0][t], wins[1][t], strict=True)], float)
    means = diffs[np.random.default_rng(0).integers(0, len(diffs), (resamples, len(diffs)))].mean(1)
    low, high = np.percentile(means, [2.5, 97.5])
    only = int((diffs > 0).sum()), int((diffs < 0).sum())
    return {"points": 100 * diffs.mean(), "only_a": only[0], "only_b": only[1], "interval": (100 * low, 100 * high)}


def interval_text(difference: dict) -> str:
    """A `paired_difference`'s 95% interval as a table writes it, "[-19.5, -5.0]" (never "-0.0")."""
    return "[{:+.1f}, {:+.1f}]".format(*(round(x, 1) + 0.0 for x in difference["interval"]))
