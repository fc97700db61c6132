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

plus the scripted expert (ceiling) and the random agent (floor) on the same chains. Writes
benchmarks/results/experiments/ablations.{json,md}. Steps are cached in --work (see lab.py).
"""

from __future__ import annotations

import lab
import tables

PAPER = {"GR-MG": 4.04, "w/o progress": 3.76, "w/o text": 3.46, "w/o goal image": 3.42}


def main() -> None:
    x = lab.Lab("ablations", lab.parse_args(__doc__))
    rows: dict[str, list[dict]] = {k: [] for k in [*PAPER, tables.CEILING, tables.FLOOR]}
    sizes = {}
    for seed in x.seeds:
        full = x.data("full", seed)
        sizes[seed] = {"train (A-C)": x.sizes(full)}
        goalgen, policy = x.goalgen(full, seed), x.policy(full, seed)
        agents = {
            "GR-MG": (policy, goalgen),
            "w/o progress": (policy, x.goalgen(full, seed, progress=False)),
            "w/o text": (x.policy(full, seed, text=False), goalgen),
            "w/o goal image": (x.policy(full, seed, goal_image=False), None),
        }
        for label, (pol, gen) in agents.items():
            rows[label].append(x.chains("grmg", seed, pol, gen, name=label))
        for label, report in x.bounds(seed).items():
            rows[label].append(report)
    x.write_chains("Table I (top): ABC->D, GR-MG and its ablations", rows, PAPER, {"data": sizes})


if __name__ == "__main__":
    main()
