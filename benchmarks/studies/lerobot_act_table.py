"""The side-by-side table of benchmarks/studies/lerobot_act.py: GR-MG, LeRobot's ACT, blind replay,
random and the expert on single tasks (A, D) and chains on D, the data and the budgets, and one
generated sentence saying which of GR-MG and ACT wins, by how much, and whether that is beyond noise.

Noise: a mean task success over N attempts has a binomial standard error; a chains average length
over C chains the standard error of the per-chain lengths (recovered from the report's
``success_rates``: P(length >= k)). A lead of more than two standard errors of the difference is a
win; a smaller one is "level".
"""

from __future__ import annotations

import math

from agent_tasks import pct

ROWS = {"grmg": "GR-MG (generated goals)", "act": "LeRobot ACT", "replay": "blind replay", "random": "random",
        "expert": "expert"}  # fmt: skip
MEASURES = (  # (report key, label in the sentence)
    ("tasks_A", "single tasks on A"),
    ("tasks_D", "single tasks on held-out D"),
    ("chains_D", "chains on D (average length of 5)"),
)


def value_and_error(report: dict) -> tuple[float, float]:
    """The measure a report gives (mean task success, or chain average length) and its standard error."""
    if "avg_len" in report:
        n = report["chains"]
        at_least = [1.0, *report["success_rates"], 0.0]  # P(length >= k), k = 0..6
        shares = [at_least[k] - at_least[k + 1] for k in range(len(at_least) - 1)]  # P(length = k)
        mean = sum(k * p for k, p in enumerate(shares))
        var = sum(p * (k - mean) ** 2 for k, p in enumerate(shares))
        return report["avg_len"], math.sqrt(var / max(n, 1))
    attempts = sum(int(t["attempts"]) for t in report["per_task"].values())
    p = report["mean_task_success"]
    return p, math.sqrt(p * (1 - p) / max(attempts, 1))


def _shown(key: str, v: float) -> str:
    return f"{v:.2f}" if key == "chains_D" else pct(v)


def _lead(key: str, d: float) -> str:
    return f"{d:+.2f}" if key == "chains_D" else f"{100 * d:+.1f} points"


def verdict(grmg: dict, act: dict) -> str:
    """One sentence: who wins on the measures both have, by how much, and which leads are noise."""
    parts, ahead = [], {"GR-MG": 0, "ACT": 0}
    for key, label in MEASURES:
        if key not in grmg or key not in act:
            continue
        (g, ge), (a, ae) = value_and_error(grmg[key]), value_and_error(act[key])
        d, se = g - a, math.hypot(ge, ae)
        noise = abs(d) <= 2 * se
        if not noise:
            ahead["GR-MG" if d > 0 else "ACT"] += 1
        tail = " (level: within two standard errors)" if noise else ""
        parts.append(
            f"{label} {_shown(key, g)} vs {_shown(key, a)} ({_lead(key, d)}, ± {_lead(key, 2 * se)[1:]}){tail}"
        )
    if not parts:
        return "No measure was run for both GR-MG and ACT."
    if ahead["GR-MG"] and ahead["ACT"]:
        head = f"Mixed: GR-MG is ahead on {ahead['GR-MG']} measure(s), ACT on {ahead['ACT']}"
    elif ahead["GR-MG"] or ahead["ACT"]:
        winner = "GR-MG" if ahead["GR-MG"] else "ACT"
        head = f"{winner} wins, beyond noise on {max(ahead.values())} of {len(parts)} measures"
    else:
        head = "Neither wins beyond noise"
    return f"{head} (GR-MG vs ACT, difference ± two standard errors): " + "; ".join(parts) + "."


def main_table(rows: dict[str, dict], variants: list[str]) -> list[str]:
    head = [*(f"tasks on {v}" for v in variants), "chains on D: avg length", "1 in a row"]
    lines = ["| agent | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for key, runs in rows.items():
        cells = [pct(runs.get(f"tasks_{v}", {}).get("mean_task_success")) for v in variants]
        chains = runs.get("chains_D")
        cells += [f"{chains['avg_len']:.2f}", pct(chains["success_rates"][0])] if chains else ["-", "-"]
        lines.append(f"| {ROWS.get(key, key)} | " + " | ".join(cells) + " |")
    return lines


def per_task_table(grmg: dict, act: dict, variants: list[str]) -> list[str]:
    """Successes / attempts of GR-MG and ACT per task, on every variant both ran."""
    shared = [v for v in variants if f"tasks_{v}" in grmg and f"tasks_{v}" in act]
    if not shared:
        return []
    head = [f"{who} on {v}" for v in shared for who in ("GR-MG", "ACT")]
    lines = ["| task | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for task in act[f"tasks_{shared[0]}"]["per_task"]:
        cells = []
        for v in shared:
            for report in (grmg[f"tasks_{v}"], act[f"tasks_{v}"]):
                t = report["per_task"].get(task)
                cells.append(f"{int(t['successes'])}/{int(t['attempts'])}" if t else "-")
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    return lines


def budget_table(act: dict, ours: dict) -> list[str]:
    """ACT's training budget next to the shipped GR-MG policy's."""
    t = act
    stopped = " (stopped at the budget)" if t["stopped_at_budget"] else " (finished its --steps)"
    ours_min = "not given (--default-train-min)" if ours["train_min"] is None else f"{ours['train_min']:.1f} min"
    spd = t.get("seconds_per_step")
    rows = [
        ("training wall-clock", f"{t['wall_s'] / 60:.1f} min of a {t['budget_min']:g} min budget{stopped}", ours_min),
        ("steps (the evaluated checkpoint)", f"{t['checkpoint_step']} (saved {t['checkpoint_at_s'] / 60:.1f} min in)",
         str(ours["steps"])),
        ("batch size", str(t["batch_size"]), str(ours["batch_size"])),
        ("seconds per step (last logged)", "-" if spd is None else f"{spd:.2f}", "-"),
        ("torch threads", str(t["threads"]), ours["threads"]),
        ("parameters in the checkpoint", f"{t['parameters'] / 1e6:.1f} M",
         f"{ours['policy_parameters'] / 1e6:.2f} M policy + {ours['goalgen_parameters'] / 1e6:.2f} M goal generator"),
        ("vision", "ResNet-18 trained from scratch (no downloaded weights)",
         f"frozen ImageNet {ours['backbone']} features (its weights ship in a PyPI package)"),
        ("language", "none (ACT has no text input)", "the instruction, and a generated goal image"),
        ("cameras", f"static + wrist at {t['image_size']} px", ours["cameras"]),
    ]  # fmt: skip
    return ["| | LeRobot ACT | GR-MG default policy |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]
