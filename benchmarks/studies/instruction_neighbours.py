"""How far does the text encoder carry a new phrasing? Each phrasing of an instructions file (the
unseen-instructions setting, `grmg eval --instructions`) beside the training phrasing nearest to it
in the policy's text space: the pooled all-MiniLM-L6-v2 sentence embedding (`grmg.text`), by cosine.

    python benchmarks/studies/instruction_neighbours.py [--instructions FILE] [--out STEM]

Why. Every model here reads an instruction only through that embedding and has seen three phrasings
of each task. A policy that is smooth in the embedding can at best treat a new phrasing as it treats
the training phrasings near it, so a phrasing whose nearest training phrasing belongs to another task
is one it will likely do the wrong task for, however well it learnt the training phrasings. The
table says which phrasings of the file are such, before any rollout is run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the shared report.py

from report import RESULTS, add_out_option, markdown_table, save, settings, shown

ROOT = Path(__file__).resolve().parents[2]
UNSEEN = ROOT / "benchmarks" / "studies" / "experiments" / "unseen_instructions.json"


def neighbours(given: dict[str, str]) -> list[dict]:
    """Per task of ``given`` (task -> phrasing): the nearest training phrasing, its task and cosine, and
    the best cosine to a training phrasing of the task itself."""
    import torch

    from grmg.sim.tasks import TASKS
    from grmg.text import get_text_encoder

    encoder = get_text_encoder(torch.device("cpu"))
    train = [(task.name, text) for task in TASKS.values() for text in task.instructions]
    unit = lambda texts: torch.nn.functional.normalize(encoder.encode(texts).pooled.float(), dim=-1)  # noqa: E731
    cosines = unit(list(given.values())) @ unit([text for _, text in train]).T
    rows = []
    for (task, text), row in zip(given.items(), cosines.tolist(), strict=True):
        best = max(range(len(train)), key=row.__getitem__)
        own = max(c for c, (name, _) in zip(row, train, strict=True) if name == task)
        rows.append({"task": task, "given": text, "nearest": train[best][1], "nearest_task": train[best][0],
                     "cosine": round(row[best], 3), "own_task_cosine": round(own, 3)})  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--instructions", type=Path, default=UNSEEN, help=f"task -> phrasing JSON (default {shown(UNSEEN)})"
    )
    add_out_option(parser, RESULTS / "instruction_neighbours")
    args = parser.parse_args()
    from grmg.agents.instructions import load_instructions

    try:
        given = load_instructions(args.instructions)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    rows = neighbours(given)
    wrong = [r for r in rows if r["nearest_task"] != r["task"]]
    headers = ["task", "given phrasing", "nearest training phrasing", "its task", "cosine", "best of own task"]
    table = [
        [r["task"], r["given"], r["nearest"],
         "its own" if r["nearest_task"] == r["task"] else f"**{r['nearest_task']}**",
         f"{r['cosine']:.2f}", f"{r['own_task_cosine']:.2f}"]
        for r in rows
    ]  # fmt: skip
    md = markdown_table(f"Nearest training phrasing of each phrasing of {shown(args.instructions)}", headers, table)
    md += (
        f"\n{len(wrong)} of {len(rows)} phrasings are nearer to a training phrasing of another task than to any of "
        f"their own task's ({', '.join(r['task'] for r in wrong) or 'none'}). Cosine of pooled all-MiniLM-L6-v2 "
        "embeddings, the policy's text input; training phrasings: `grmg tasks`.\n"
    )
    save(args.out, md, {"settings": settings(args), "rows": rows, "other_task": len(wrong)})


if __name__ == "__main__":
    main()
