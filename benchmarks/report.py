"""Writing a benchmark's result: a Markdown table printed and saved with the raw numbers as JSON."""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def markdown_table(title: str, headers: list[str], rows: list[list[str]]) -> str:
    lines = [f"# {title}\n", "| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def save(name: str, md: str, data: dict) -> None:
    """Print the table and write results/<name>.md and results/<name>.json."""
    print(md)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{name}.md").write_text(md)
    (RESULTS / f"{name}.json").write_text(json.dumps(data, indent=1))
