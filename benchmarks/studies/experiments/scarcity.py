"""The paper's Table I (bottom) on our benchmark: GR-MG with 10% of the fully-annotated data, with
and without pretraining the policy on unlabelled (`no_text`) play data.

    MUJOCO_GL=egl python benchmarks/studies/experiments/scarcity.py --scale tiny [--seeds N] [--work DIR]

Per seed: expert demonstrations of A-C and unlabelled play episodes (`grmg data generate`, `--play`);
one goal generator trained on the same 10% of the demonstrations the policies see (the first 10% of
each task's episodes, the selection `--fraction 0.1` makes, as a folder of hard links); then

  GR-MG, 10% + play pretraining   `grmg train policy --stage pretrain` on the play data, then
                                  `--stage finetune --init PRE --fraction 0.1`
  GR-MG, 10%, no pretraining      `--stage finetune --fraction 0.1` from scratch ("w/o part. ann. data")
  GR-MG, 100% (reference)         the ablations experiment's GR-MG (shared when --work is shared)

each on chains of 5 on D, with the scripted expert (ceiling) and the random agent (floor) on the same
chains. Writes benchmarks/results/experiments/scarcity.{json,md}.
"""

from __future__ import annotations

import lab
import tables

WITH, WITHOUT, FULL = "GR-MG, 10% + play pretraining", "GR-MG, 10%, no pretraining", "GR-MG, 100% (reference)"
PAPER = {FULL: 4.04, WITH: 3.11, WITHOUT: 2.33}  # the paper's order, best first


def main() -> None:
    x = lab.Lab("scarcity", lab.parse_args(__doc__))
    rows: dict[str, list[dict]] = {k: [] for k in [*PAPER, tables.CEILING, tables.FLOOR]}
    sizes = {}
    losses: dict[str, list[float | None]] = {k: [] for k in PAPER}
    for seed in x.seeds:
        full, play = x.data("full", seed), x.data("play", seed)
        tenth = x.compose(f"full10-s{seed}", [full], fraction=0.1)
        sizes[seed] = {"all demos (A-C)": x.sizes(full), "10% demos": x.sizes(tenth), "play": x.sizes(play)}
        goalgen = x.goalgen(tenth, seed)
        pretrained = x.policy(play, seed, stage="pretrain")
        agents = {
            WITH: (x.policy(full, seed, init=pretrained, fraction=0.1), goalgen),
            WITHOUT: (x.policy(full, seed, fraction=0.1), goalgen),
            FULL: (x.policy(full, seed), x.goalgen(full, seed)),
        }
        for label, (pol, gen) in agents.items():
            rows[label].append(x.chains("grmg", seed, pol, gen, name=label))
            losses[label].append(lab.final_loss(pol).get("final_loss"))
        for label, report in x.bounds(seed).items():
            rows[label].append(report)
    title = "Table I (bottom): 10% of the fully-annotated data, with and without play pretraining"
    fit = "; ".join(f"{k} {', '.join(map(str, v))}" for k, v in losses.items())
    x.write_chains(
        title,
        rows,
        PAPER,
        {"data": sizes, "final_policy_loss": losses},
        note=f"Last logged training loss of each policy per seed (its fit to its own training data, "
        f"not a held-out score; lower is better): {fit}.\n",
    )


if __name__ == "__main__":
    main()
