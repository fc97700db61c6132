"""The paper's Table I (bottom) on our benchmark: GR-MG with 10% of the fully-annotated data, with
and without the partially-annotated data.

    MUJOCO_GL=egl python benchmarks/studies/experiments/scarcity.py --scale tiny [--seeds N] [--work DIR]

Per seed: expert demonstrations of A-C, unlabelled play episodes (`grmg data generate --play`) and
hand-embodiment no_action episodes (`--embodiment hand`, the stand-in for videos without actions);
the first 10% of each task's demonstrations (the selection `--fraction 0.1` makes, as a folder of
hard links); then

  GR-MG, 10% + partial data   the goal generator on the 10% plus the hand episodes; the policy
                              pretrained on the play data (`--stage pretrain`), then finetuned on
                              the 10% (`--stage finetune --init PRE --fraction 0.1`)
  GR-MG, 10%, no partial data the goal generator on the 10%; the policy finetuned on the 10% from
                              scratch (the paper's "w/o part. ann. data", here without either kind)
  GR-MG, 100% (reference)     the ablations experiment's GR-MG (shared when --work is shared)
  w/o goal image, 10%         the text-only policy (`--no-goal-image`) finetuned on the 10%, no goal
                              generator: not in the paper's table, but the ablation that says
                              whether the goal image pays where labels are scarce, since a policy
                              that reads no goal cannot learn from play without text

each on chains of 5 on D (and single tasks on D where the scale has them), with the scripted expert
(ceiling) and the random agent (floor) on the same chains; the reading compares GR-MG with partial
data against the text-only policy as well as the paper's rows with each other. The paper's own
ablation leaves the goal generator as it is and takes only the play data away from the policy; this
one takes both kinds of partial data away. Writes benchmarks/results/experiments/scarcity.{json,md}.
"""

from __future__ import annotations

from pathlib import Path

import lab
import tables

WITH, WITHOUT, FULL = "GR-MG, 10% + partial data", "GR-MG, 10%, no partial data", "GR-MG, 100% (reference)"
PAPER = {FULL: 4.04, WITH: 3.11, WITHOUT: 2.33}  # the paper's order, best first
TEXT_ONLY = "w/o goal image, 10%"  # not in the paper's table
BOUNDS = {tables.CEILING: "expert", tables.FLOOR: "random"}


def tenth(x: lab.Lab, seed: int) -> Path:
    """The folder of the first 10% of each task's demonstrations of `seed` (what `--fraction 0.1` selects)."""
    return x.compose(f"full10-s{seed}", [x.data("full", seed)], fraction=0.1)


def models(x: lab.Lab, label: str, seed: int) -> tuple:
    """(agent, policy, goal generator) of a row, trained or found in the work folder when its turn comes."""
    if label in BOUNDS:
        return BOUNDS[label], None, None
    full = x.data("full", seed)
    if label == TEXT_ONLY:
        return "grmg", x.policy(full, seed, fraction=0.1, goal_image=False), None
    if label == FULL:
        return "grmg", x.policy(full, seed), x.goalgen(full, seed)
    if label == WITHOUT:
        return "grmg", x.policy(full, seed, fraction=0.1), x.goalgen(tenth(x, seed), seed)
    pretrained = x.policy(x.data("play", seed), seed, stage="pretrain")
    with_hand = x.compose(f"full10+hand-s{seed}", [tenth(x, seed), x.data("hand", seed)])
    return "grmg", x.policy(full, seed, init=pretrained, fraction=0.1), x.goalgen(with_hand, seed)


def evaluate(x: lab.Lab, label: str, seed: int) -> tuple[dict, dict | None, float | None]:
    """A row's chains on D, single tasks on D where the scale has them, and its policy's last loss."""
    agent, policy, goalgen = models(x, label, seed)
    chains = x.chains(agent, seed, policy, goalgen, name=label)
    tasks = x.tasks(agent, seed, policy, goalgen, name=label) if x.scale.resets else None
    return chains, tasks, x.final_loss(policy).get("final_loss") if policy and policy != lab.SHIPPED else None


def data_sizes(x: lab.Lab, seed: int) -> dict[str, dict]:
    """Episodes and frames of each data part of `seed` that is made (`Lab.sizes_made`)."""
    return x.sizes_made(
        {
            "all demos (A-C)": lambda: x.data("full", seed),
            "10% demos": lambda: tenth(x, seed),
            "play": lambda: x.data("play", seed),
            "hand": lambda: x.data("hand", seed),
        }
    )


def main() -> None:
    x = lab.Lab("scarcity", lab.parse_args(__doc__))
    chains: dict[str, list[dict]] = {k: [] for k in [*PAPER, TEXT_ONLY, *BOUNDS]}
    singles: dict[str, list[dict]] = {k: [] for k in chains}
    losses: dict[str, list[float | None]] = {k: [] for k in [*PAPER, TEXT_ONLY]}
    sizes = {}
    for seed in x.seeds:
        for label in x.rows([TEXT_ONLY, WITHOUT, WITH, *BOUNDS, FULL], seed):  # the cheapest first
            if done := x.row(label, seed, evaluate, x, label, seed):
                chains[label].append(done[0])
                singles[label].append(done[1])
                if label in losses:
                    losses[label].append(done[2])
        if x.only is None:  # a table is written: what the seed's rows trained on
            sizes[seed] = data_sizes(x, seed)
    title = "Table I (bottom): 10% of the fully-annotated data, with and without the partially-annotated data"
    fit = "; ".join(
        f"{k} {', '.join('none' if v is None else str(v) for v in vs)}"
        for k, vs in losses.items()
        if k not in x.missing
    )
    rows, tasks = x.complete(chains), x.complete(singles) if x.scale.resets else None
    against = (
        f"Against the text-only policy on the same 10%: {tables.versus_first(rows, [WITH, TEXT_ONLY], tasks)}\n\n"
        if WITH in rows and TEXT_ONLY in rows
        else ""
    )
    x.write_chains(
        title,
        rows,
        {k: v for k, v in PAPER.items() if k not in x.missing},
        {"data": sizes, "final_policy_loss": losses},
        note=f"{against}Last logged training loss of each policy per seed (its fit to its own training data, "
        f"not a held-out score; lower is better; none for the shipped default): {fit}.\n",
        tasks=tasks,
        partial=(x.partial(chains), x.partial(singles) if x.scale.resets else None),
    )


if __name__ == "__main__":
    main()
