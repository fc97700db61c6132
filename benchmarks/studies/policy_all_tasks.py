"""A policy trained on all 20 tasks, read at three points of one run: the table of
benchmarks/results/policy_all_tasks.md, built from the results it collects (nothing is run here).

    python benchmarks/studies/policy_all_tasks.py [--steps 1000,3000,5000] [--out benchmarks/results/policy_all_tasks]

Per policy step it reads `goal_source_A_all_tasks_step<N>.json` (benchmarks/studies/goal_source.py on
all 20 tasks: the oracle goal against the GR-MG agent's generated goals, from the same initial
states) and, where they exist, `chains_A_all_tasks_step<N>.json` and `chains_D_all_tasks_step<N>.json`
(`grmg eval --agent grmg ... --json`). The last row is the shipped six-task policy: its own
`goal_source_A.json`, `chains_A_shipped_default.json` and the model card's chains on D
(grmg/pretrained/default/eval.json). Single-task cells count successes over the initial states tried,
articulated tasks (the six the shipped policy knows) apart from the 14 block tasks; "mean" is the
mean of the per-task rates, as goal_source.py's own table gives it. How the runs were made and what
they mean: policy_all_tasks.notes.md beside the table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

from report import CHECKOUT, RESULTS, add_out_option, markdown_table, save

ARTICULATED = ("open_drawer", "close_drawer", "slide_door_left", "slide_door_right", "turn_on_light", "turn_off_light")
ORACLE, GENERATED = "oracle goal", "generated goals (GR-MG agent)"
SHIPPED_CARD = CHECKOUT / "grmg" / "pretrained" / "default" / "eval.json"


def read(name: str) -> dict | None:
    path = RESULTS / name
    return json.loads(path.read_text()) if path.exists() else None


def single_tasks(per_task: dict[str, list[bool]], split: bool = True) -> str:
    """'9/18 · 5/39 · 23%': successes on the articulated and the block tasks, then the task mean."""
    rates = [sum(v) / len(v) for v in per_task.values() if v]
    mean = f"{100 * sum(rates) / len(rates):.0f}%"
    groups = [[t for t in per_task if (t in ARTICULATED) == articulated] for articulated in (True, False)]
    counts = [f"{sum(sum(per_task[t]) for t in g)}/{sum(len(per_task[t]) for t in g)}" for g in groups if g]
    return " · ".join([*counts, mean]) if split else counts[0]


def chains(report: dict | None) -> str:
    """'15% (0.15)': the share of chains whose first task succeeded, and the average length."""
    return "–" if report is None else f"{100 * report['success_rates'][0]:.0f}% ({report['avg_len']:.2f})"


def shipped_row() -> list[str]:
    goals = read("goal_source_A.json")
    card = json.loads(SHIPPED_CARD.read_text())
    on_d = next(r for r in card["chains"] if r["agent"] == "GR-MG (default)" and r["variant"] == "D")
    return [
        "shipped six-task policy",
        f"{single_tasks(goals['results'][ORACLE], split=False)} on its six tasks (goal_source_A.md)",
        single_tasks(goals["results"][GENERATED], split=False),
        chains(read("chains_A_shipped_default.json")),
        f"{chains(on_d)}, {on_d['chains']} chains (MODEL_CARD.md)",
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", default="1000,3000,5000", help="policy steps with results (default 1000,3000,5000)")
    add_out_option(ap, RESULTS / "policy_all_tasks")
    args = ap.parse_args()
    rows, sources, chain_counts = [], {}, set()
    for step in args.steps.split(","):
        name = f"goal_source_A_all_tasks_step{step}.json"
        goals = read(name)
        if goals is None:
            raise SystemExit(f"policy_all_tasks: {RESULTS / name} is missing")
        reports = {v: read(f"chains_{v}_all_tasks_step{step}.json") for v in "AD"}
        chain_counts |= {r["chains"] for r in reports.values() if r}
        chain_settings = {f"chains_{v}": r and r["settings"] for v, r in reports.items()}
        sources[step] = {"goal_source": goals["settings"], **chain_settings}
        rows.append([step, single_tasks(goals["results"][ORACLE]), single_tasks(goals["results"][GENERATED]),
                     chains(reports["A"]), chains(reports["D"])])  # fmt: skip
    rows.append(shipped_row())
    cells = "articulated · blocks · mean"
    headers = ["policy step", f"oracle goal: {cells}", f"generated goals: {cells}", "chains on A: 1 task (avg len)",
               "chains on D: 1 task (avg len)"]  # fmt: skip
    single = {(s["goal_source"]["seeds"], s["goal_source"]["max_steps"]) for s in sources.values()}
    md = markdown_table("A policy trained on all 20 tasks: does training longer make chains work?", headers, rows)
    md += "\n" + "; ".join(f"{n} initial states per task, at most {m} steps" for n, m in sorted(single))
    md += " on variant A, the same states for both goal sources. Chains of 5: "
    md += " / ".join(str(n) for n in sorted(chain_counts)) + " per variant, the same chains for every row. "
    md += "How the runs were made and what they show: `policy_all_tasks.notes.md`.\n"
    save(args.out, md, {"rows": [dict(zip(headers, row, strict=True)) for row in rows], "sources": sources})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
