"""Data without actions (the paper's claim that text-annotated videos help the goal generator): the
goal generator trained with and without hand-embodiment `no_action` episodes (a floating gripper
doing the same tasks, our stand-in for human videos), scored on the held-out variant D and on
unseen instructions.

    MUJOCO_GL=egl python benchmarks/studies/experiments/no_action.py --scale tiny [--seeds N] [--work DIR]

Per seed: expert demonstrations of A-C, hand episodes of A-C and expert demonstrations of D
(`grmg data generate`, `--embodiment hand`); two goal generators (`grmg train goalgen`), one on the
demonstrations alone and one on the demonstrations plus the hand episodes (a folder of hard links to
both); one GR-MG policy on the demonstrations (`grmg train policy --stage finetune`). Each goal
generator is scored

  - by `grmg eval --goal-images` on the D demonstrations, with their training phrasings and relabelled
    with unseen_instructions.json (a phrasing per task that no training episode uses), and
  - in chains of 5 on D with that policy, with the training phrasings and with `--instructions
    unseen_instructions.json`, beside the scripted expert (ceiling) and the random agent (floor),
    which ignore the text and so bound both.

The demonstrations-only generator and that policy are Table I's GR-MG when --work is shared (at
`--scale shipped` its seed 0 is the shipped default), so only the hand row trains a model of its
own; `--only SEED --row LABEL` runs a seed's rows one at a time.
Writes benchmarks/results/experiments/no_action.{json,md}.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import lab
import tables

WITHOUT, WITH = "demos only", "demos + hand no_action"
BOUNDS = (tables.CEILING, tables.FLOOR)
ROWS = [WITHOUT, tables.COPY, *BOUNDS, WITH]  # the cheapest first: only WITH trains a model of its own
WHERE = ("D", "D, unseen instructions")
CLAIM = "the paper's claimed direction"


def mixed(x: lab.Lab, seed: int) -> Path:
    """The demonstrations and the hand episodes of `seed` in one folder (hard links to both)."""
    return x.compose(f"full+hand-s{seed}", [x.data("full", seed), x.data("hand", seed)])


def evaluate(x: lab.Lab, label: str, seed: int, unseen: dict[str, str]) -> dict[str, tuple[dict | None, dict | None]]:
    """A row's (goal-image scores, chains) on D and on D with unseen_instructions.json's phrasings,
    None where the row has none: the bounds read no instruction and generate no goal, so their
    chains stand for both; copying the current frame is scored on the frames the generators are,
    read from the demos-only generator's evaluation (only its image size and goal offset matter)."""
    if label in BOUNDS:
        report = x.bounds(seed)[label]
        return {where: (None, report) for where in WHERE}
    full, test = x.data("full", seed), x.data("test", seed)
    tests = dict(zip(WHERE, (test, x.relabelled(test, unseen)), strict=True))
    goalgen = x.goalgen(mixed(x, seed) if label == WITH else full, seed)
    if label == tables.COPY:
        return {where: (x.copy_current(goalgen, folder, "all", seed), None) for where, folder in tests.items()}
    policy = x.policy(full, seed)
    return {
        where: (
            x.goal_images(goalgen, folder, "all", seed, name=label),
            x.chains("grmg", seed, policy, goalgen, None if where == "D" else lab.UNSEEN, f"GR-MG, goals from {label}"),
        )
        for where, folder in tests.items()
    }


def reading(x: lab.Lab, goals: dict[str, list[dict]], chains: dict[str, list[dict]], where: str) -> list[str]:
    """The sentences comparing the rows of `where` that every seed has run."""
    out = []
    if WITH in goals and WITHOUT in goals:
        for metric in ("psnr", "ssim"):
            values = {k: tables.mean_sd([tables.full_frame(e)[metric] for e in goals[k]])[0] for k in (WITH, WITHOUT)}
            out.append(f"Goal {metric.upper()}, {where}: {tables.ordering(values, [WITH, WITHOUT], 3, CLAIM)}")
        out.append(f"Paired, {where}: {tables.paired(goals, WITH, WITHOUT)}.")
    if tables.COPY in goals and len(goals) > 1:
        out.append(f"Against the reference, {where}: {tables.versus_copy(goals)}")
    if learnt := [k for k in (WITH, WITHOUT) if k in chains]:
        out.append(f"Chains, {where}: {x.reading(chains, learnt, CLAIM).split(chr(10))[0]}")
    return out


def main() -> None:
    x = lab.Lab("no_action", lab.parse_args(__doc__))
    unseen = json.loads(lab.UNSEEN.read_text())
    goals = {where: {k: [] for k in (WITHOUT, WITH, tables.COPY)} for where in WHERE}
    chains = {where: {k: [] for k in (WITHOUT, WITH, *BOUNDS)} for where in WHERE}
    sizes = {}
    for seed in x.seeds:
        for label in x.rows(ROWS, seed):
            if done := x.row(label, seed, evaluate, x, label, seed, unseen):
                for where, (scores, report) in done.items():
                    if scores is not None:
                        goals[where][label].append(scores)
                    if report is not None:
                        chains[where][label].append(report)
        if x.only is None:
            parts = {
                "demos (A-C)": functools.partial(x.data, "full", seed),
                "demos + hand": functools.partial(mixed, x, seed),
                "test (D)": functools.partial(x.data, "test", seed),
            }
            sizes[seed] = x.sizes_made(parts)
    by_part = {"goal_images": goals, "chains": chains}
    complete = {part: {w: x.complete(rows[w]) for w in WHERE} for part, rows in by_part.items()}
    partial = {part: {w: x.partial(rows[w]) for w in WHERE} for part, rows in by_part.items()}
    sections, said, later = [], [], []
    for where in WHERE:
        scored, run = complete["goal_images"][where], complete["chains"][where]
        if scored:
            sections.append(tables.goal_table(f"Goal images, {where}", scored))
        sections.append(tables.chain_table(run, {}, where=f"on {where}, GR-MG with each goal generator"))
        said += reading(x, scored, run, where)
        if rows := partial["goal_images"][where]:
            later.append(tables.goal_table(f"Goal images, {where}, {lab.LATER}", rows))
        if rows := partial["chains"][where]:
            later.append(tables.chain_table(rows, {}, where=f"on {where}, {lab.LATER}"))
    x.write(
        "Data without actions: goal generator with and without hand no_action episodes",
        [
            *sections,
            "The paper reports no number for this comparison on CALVIN (it has no action-free data); "
            "its claim is the direction: action-free data helps the goal generator generalise.\n",
            "## Reading\n",
            tables.bullets(said),
            "What limits it: "
            + x.goal_limits()
            + " The hand episodes show the same tasks in the same scenes from a body "
            "that looks different (a gripper with no arm), so with this little data they may as easily blur what "
            "the arm looks like as help the generator generalise.\n",
            *([*later, lab.NOT_COMPARED] if later else []),
        ],
        {
            "data": sizes,
            "unseen_instructions": unseen,
            "results": complete,
            **({"partial_results": partial} if later else {}),
        },
    )


if __name__ == "__main__":
    main()
