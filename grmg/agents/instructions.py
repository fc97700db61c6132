"""The unseen-instructions setting (the paper's: every task phrased in words never trained on): a
JSON file mapping task names to the text the agent is given instead of the task's own phrasing.

Checked whole before any chain runs, so a typo in a task name cannot silently fall back to the
training phrasing for that task; every problem is reported at once, naming the file and the key.
Tasks the file leaves out keep their first training phrasing.
"""

from __future__ import annotations

import json
from pathlib import Path

from grmg.episodes.labels import validate_label
from grmg.sim.tasks import TASKS


def load_instructions(path: str | Path) -> dict[str, str]:
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read the instructions file ({e})") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{path}: expected a non-empty JSON object mapping task names to instructions")
    problems, out = [], {}
    for name, text in data.items():
        if name not in TASKS:
            problems.append(f"unknown task {name!r}")
            continue
        try:
            out[name] = validate_label(text)
        except ValueError as e:
            problems.append(f"task {name!r}: {e}")
    if problems:
        raise ValueError(f"{path}: " + "; ".join(problems) + " (`grmg tasks` lists the task names)")
    return out
