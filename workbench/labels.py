"""What the instruction field and the "No text label" checkbox mean for an episode.

Three outcomes are all normal (docs/architecture.md, "What the user does"): typed or picked text gives a
``full`` episode, the checkbox or an empty field gives ``no_text``. When the text is one of a task's
phrasings (compared without case, surrounding space or a final full stop), the episode also gets
that task's name, and its success predicate is evaluated when the episode is saved.
"""

from __future__ import annotations

from dataclasses import dataclass

from grmg.sim.tasks import TASKS


def _normalise(text: str) -> str:
    return " ".join(text.lower().split()).rstrip(".")


_TASK_OF_PHRASE = {_normalise(p): t.name for t in TASKS.values() for p in t.instructions}


@dataclass(frozen=True)
class Label:
    instruction: str  # "" means no text
    task: str  # "" when the instruction matches no task

    @property
    def annotation(self) -> str:
        return "full" if self.instruction else "no_text"


def suggestions() -> list[str]:
    """Every task's phrasings, in registry order: the instruction field's suggestions."""
    return [p for t in TASKS.values() for p in t.instructions]


def match_task(instruction: str) -> str:
    """The name of the task one of whose phrasings the instruction is, or ""."""
    return _TASK_OF_PHRASE.get(_normalise(instruction), "")


def resolve_label(text: str, no_text: bool) -> Label:
    """The label of an episode from the instruction field and the checkbox (checkbox wins)."""
    instruction = "" if no_text else " ".join(text.split())
    return Label(instruction, match_task(instruction) if instruction else "")
