"""Real single-task reports of the scripted agents (no rendering), for the tests of code that reads
`grmg eval --mode tasks` reports."""

from __future__ import annotations

from grmg.evaluation.tasks import evaluate_tasks
from grmg.sim.env import EnvConfig


def task_report(make_agent, variant: str, tasks: list[str], resets: int, seed: int, max_steps: int) -> dict:
    """The JSON report of `make_agent` on `tasks` of `variant`, `resets` resets each from `seed`."""
    env = EnvConfig(variant=variant, image_size=64, render=False)
    report = evaluate_tasks(
        make_agent, variant, resets=resets, seed=seed, tasks=tasks, max_steps=max_steps, env_config=env, progress=False
    )
    return report.to_json()
