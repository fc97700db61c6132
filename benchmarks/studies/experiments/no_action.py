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

Writes benchmarks/results/experiments/no_action.{json,md}.
"""

from __future__ import annotations

import json

import lab
import tables

WITHOUT, WITH = "demos only", "demos + hand no_action"
CLAIM = "the paper's claimed direction"


def main() -> None:
    x = lab.Lab("no_action", lab.parse_args(__doc__))
    unseen = json.loads(lab.UNSEEN.read_text())
    goals = {where: {k: [] for k in (WITHOUT, WITH, tables.COPY)} for where in ("D", "D, unseen instructions")}
    chains = {where: {k: [] for k in (WITHOUT, WITH, tables.CEILING, tables.FLOOR)} for where in goals}
    sizes = {}
    for seed in x.seeds:
        full, hand, test = x.data("full", seed), x.data("hand", seed), x.data("test", seed)
        mixed = x.compose(f"full+hand-s{seed}", [full, hand])
        tests = {"D": test, "D, unseen instructions": x.relabelled(test, unseen)}
        sizes[seed] = {"demos (A-C)": x.sizes(full), "demos + hand": x.sizes(mixed), "test (D)": x.sizes(test)}
        policy = x.policy(full, seed)
        for label, data in ((WITHOUT, full), (WITH, mixed)):
            goalgen = x.goalgen(data, seed)
            for where, folder in tests.items():
                goals[where][label].append(x.goal_images(goalgen, folder, "all", seed, name=label))
                words = lab.UNSEEN if where != "D" else None
                name = f"GR-MG, goals from {label}"
                chains[where][label].append(x.chains("grmg", seed, policy, goalgen, instructions=words, name=name))
        for where, folder in tests.items():  # goalgen: either run serves, only its image size and offset are used
            goals[where][tables.COPY].append(x.copy_current(goalgen, folder, "all", seed))
        for label, report in x.bounds(seed).items():
            for where in chains:
                chains[where][label].append(report)
    sections, reading = [], []
    for where in goals:
        sections.append(tables.goal_table(f"Goal images, {where}", goals[where]))
        sections.append(tables.chain_table(chains[where], {}, where=f"on {where}, GR-MG with each goal generator"))
        for metric in ("psnr", "ssim"):
            values = {
                k: tables.mean_sd([tables.full_frame(e)[metric] for e in goals[where][k]])[0] for k in (WITH, WITHOUT)
            }
            order = tables.ordering(values, [WITH, WITHOUT], digits=3, whose=CLAIM)
            reading.append(f"- Goal {metric.upper()}, {where}: {order}")
        reading.append(f"- Paired, {where}: {tables.paired(goals[where], WITH, WITHOUT)}.")
        reading.append(f"- Against the reference, {where}: {tables.versus_copy(goals[where])}")
        first = x.reading(chains[where], [WITH, WITHOUT], CLAIM).split("\n")[0]
        reading.append(f"- Chains, {where}: {first}")
    x.write(
        "Data without actions: goal generator with and without hand no_action episodes",
        [
            *sections,
            "The paper reports no number for this comparison on CALVIN (it has no action-free data); "
            "its claim is the direction: action-free data helps the goal generator generalise.\n",
            "## Reading\n",
            "\n".join(reading) + "\n",
            "What limits it: "
            + x.goal_limits()
            + " The hand episodes show the same tasks in the same scenes from a body "
            "that looks different (a gripper with no arm), so with this little data they may as easily blur what "
            "the arm looks like as help the generator generalise.\n",
        ],
        {"data": sizes, "unseen_instructions": unseen, "results": {"goal_images": goals, "chains": chains}},
    )


if __name__ == "__main__":
    main()
