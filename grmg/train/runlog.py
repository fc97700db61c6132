"""The run's loss log: `log.jsonl`, one JSON object per log interval (step, loss, lr, samples/s,
grad norm and the task's metrics), appended and flushed as training goes.

After a crash the log may run past the checkpoint the run resumes from; `truncate_after` drops
those lines (atomically) so that the resumed run's lines replace them and the log describes one run.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


class RunLog:
    def __init__(self, path: Path):
        self.path = Path(path)

    def records(self) -> list[dict[str, Any]]:
        if not self.path.exists():
            return []
        lines = self.path.read_text().splitlines()
        out = []
        for n, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                if n == len(lines):
                    break  # a line torn by a crash mid-write: the only kind of damage expected here
                raise ValueError(f"{self.path}:{n}: not a JSON line") from None
        return out

    def truncate_after(self, step: int) -> None:
        if not self.path.exists():
            return
        kept = [r for r in self.records() if r.get("step", 0) <= step]
        tmp = self.path.with_suffix(".jsonl.tmp")
        tmp.write_text("".join(json.dumps(r) + "\n" for r in kept))
        os.replace(tmp, self.path)

    def write(self, record: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a") as f:
            f.write(json.dumps(record) + "\n")
