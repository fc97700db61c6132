"""JSON round trip for the frozen dataclass configs that checkpoints store (model and training).

``from_json`` refuses unknown fields instead of dropping them: a misspelt or renamed field in a
saved config must not silently turn into the default and rebuild a different model or run.
``with_settings`` applies ``FIELD=VALUE`` strings from a command line (a sweep changes one field of a
named size without a new name per point), with the same refusal of unknown fields.
"""

from __future__ import annotations

import dataclasses
import typing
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

    def with_settings(self, settings: list[str], source: str = "--set") -> Self:
        """A copy with each ``FIELD=VALUE`` applied, the value parsed as the field's type."""
        hints = typing.get_type_hints(type(self))
        changes: dict[str, Any] = {}
        for item in settings:
            name, sep, text = item.partition("=")
            name = name.strip()
            if not sep or name not in hints:
                known = sorted(f.name for f in dataclasses.fields(self))  # type: ignore[arg-type]
                raise ValueError(f"{source} {item!r}: expected FIELD=VALUE with FIELD one of {known}")
            changes[name] = _parse(hints[name], text.strip(), f"{source} {item!r}")
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


def _parse(kind: Any, text: str, where: str) -> Any:
    if kind is bool:
        if text.lower() not in ("true", "false", "1", "0"):
            raise ValueError(f"{where}: expected true or false")
        return text.lower() in ("true", "1")
    if kind in (int, float, str):
        try:
            return kind(text)
        except ValueError:
            raise ValueError(f"{where}: expected a value of type {kind.__name__}") from None
    if typing.get_origin(kind) is tuple:  # "7,7" for a tuple[int, int] or tuple[int, ...]
        items = typing.get_args(kind)
        parts = [part.strip() for part in text.split(",")]
        element = items[0] if items else str
        if items and items[-1] is not Ellipsis and len(items) != len(parts):
            raise ValueError(f"{where}: expected {len(items)} comma-separated values")
        return tuple(_parse(element, part, where) for part in parts)
    raise ValueError(f"{where}: this field ({kind}) cannot be set from the command line")
