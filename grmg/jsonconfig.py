"""JSON round trip for the frozen dataclass configs that checkpoints store (model and training).

``from_json`` refuses unknown fields instead of dropping them: a misspelt or renamed field in a
saved config must not silently turn into the default and rebuild a different model or run.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Self


class JsonConfig:
    """Mixin for a frozen dataclass: ``to_json`` / ``from_json`` over its fields."""

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_json(cls, data: dict[str, Any], source: str = "config") -> Self:
        known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{source}: unknown {cls.__name__} field(s) {unknown}; known: {sorted(known)}")
        return cls(**data)
