"""The paper's Table I (top) on our benchmark, ABC->D: GR-MG against its three ablations.

    MUJOCO_GL=egl python benchmarks/studies/experiments/ablations.py --scale tiny [--seeds N] [--work DIR]

Per seed: expert demonstrations of variants A-C (`grmg data generate`), one goal generator with the
progress sentence and one without (`grmg train goalgen [--no-progress]`), three policies trained on
the fully-annotated data (`grmg train policy --stage finetune`, plain, `--no-text`,
`--no-goal-image`), then chains of 5 on the held-out variant D for each agent:

  GR-MG           policy + goal generator with progress
  w/o progress    the same policy + the goal generator trained without the progress sentence
  w/o text        the --no-text policy (goal image only) + the goal generator with progress
  w/o goal image  the --no-goal-image policy (text only, GR-1-like); no goal generator

plus blind replay of a demonstration, the scripted expert (ceiling) and the random agent (floor) on the
same chains, and where the scale has one (`shipped`) a LeRobot ACT row: ACT trained from scratch by
lerobot-train on the same demonstrations for the GR-MG policy's training wall-clock, then run on the
same single tasks and chains (benchmarks/studies/lerobot_act.py, in its side environment). Where the
scale has single tasks (`shipped`: 10 resets per task), every agent also runs `grmg eval --mode tasks`
on D. Every learnt agent runs the chains again with the phrasings of unseen_instructions.json, which no
training episode uses (`grmg eval --instructions`). Each agent is evaluated as soon as its models exist
(the agents without models first, then by what the models cost), so a run stopped midway has its first
rows; --table-only writes them. Writes benchmarks/results/experiments/ablations.{json,md}. Steps are
cached in --work (see lab.py).
"""

from __future__ import annotations

import lab
import tables

PAPER = {"GR-MG": 4.04, "w/o progress": 3.76, "w/o text": 3.46, "w/o goal image": 3.42}  # the paper's order
REPLAY = "blind replay of a demonstration"
FIXED = {REPLAY: "replay", tables.CEILING: "expert", tables.FLOOR: "random"}  # agents without models
ACT = "LeRobot ACT (from scratch)"
# The evaluation order: the agents without models first, then the rows by what their models cost to train
# where none is trained yet (a policy; a policy and a goal generator; a second policy; ACT, an
# uninterrupted run of a policy's time; a second goal generator)
ORDER = [*FIXED, "w/o goal image", "GR-MG", "w/o text", ACT, "w/o progress"]
PARTS = ("chains", "tasks", "unseen")  # what `evaluate` gives per row


def models(x: lab.Lab, label: str, full, seed: int) -> tuple:
    """(agent, policy, goal generator) of a row, trained or found in the work folder when its turn comes."""
    if label in FIXED:
        return FIXED[label], None, None
    policy = x.policy(full, seed, text=label != "w/o text", goal_image=label != "w/o goal image")
    goalgen = None if label == "w/o goal image" else x.goalgen(full, seed, progress=label != "w/o progress")
    return "grmg", policy, goalgen


def evaluate(x: lab.Lab, label: str, full, seed: int) -> dict[str, dict | None]:
    """A row's chains on D; for a learnt agent its chains on D with unseen_instructions.json's
    phrasings; its single tasks on D where the scale has them (the longest, last)."""
    if label == ACT:  # it reads no instruction: its unseen-instruction chains are its chains
        return {**x.act(full, seed), "unseen": None}
    agent, policy, goalgen = models(x, label, full, seed)
    chains = x.chains(agent, seed, policy, goalgen, name=label)
    unseen = x.chains(agent, seed, policy, goalgen, lab.UNSEEN, name=label) if label in PAPER else None
    tasks = x.tasks(agent, seed, policy, goalgen, name=label) if x.scale.resets else None
    return {"chains": chains, "tasks": tasks, "unseen": unseen}


def main() -> None:
    x = lab.Lab("ablations", lab.parse_args(__doc__))
    agents = [*PAPER, *([ACT] if x.scale.act_minutes else []), *FIXED]
    results: dict[str, dict[str, list[dict]]] = {part: {k: [] for k in agents} for part in PARTS}
    sizes = {}
    for seed in x.seeds:
        full = x.data("full", seed)
        sizes[seed] = {"train (A-C)": x.sizes(full)}
        for label in x.rows([k for k in ORDER if k in agents], seed):
            if done := x.row(label, seed, evaluate, x, label, full, seed):
                for part, report in done.items():
                    if report is not None:
                        results[part][label].append(report)
    rows, tasks = x.complete(results["chains"]), x.complete(results["tasks"]) if x.scale.resets else None
    learnt = [k for k in PAPER if k in rows]
    # the agents without models and ACT never read the instruction (replay picks its demonstration by the task)
    unseen = {**{k: results["unseen"][k] for k in learnt}, **{k: rows[k] for k in [ACT, *FIXED] if k in rows}}
    words = (
        tables.chain_table(unseen, {}, where="on D, unseen instructions (unseen_instructions.json)"),
        x.reading(unseen, learnt, limits=False),
        f"Against the training phrasings: {tables.unseen_cost(rows, unseen, learnt)}\n",
    )
    x.write_chains(
        "Table I (top): ABC->D, GR-MG and its ablations",
        rows,
        {k: PAPER[k] for k in learnt},
        {"data": sizes, "unseen_instructions": results["unseen"]},
        note="\n".join(words) if learnt else "",
        tasks=tasks,
        partial=(x.partial(results["chains"]), x.partial(results["tasks"]) if x.scale.resets else None),
    )


if __name__ == "__main__":
    main()
