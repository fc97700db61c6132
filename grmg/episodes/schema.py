"""Episode metadata: what one recorded episode *is*, stored as the MCAP metadata record "episode".

MCAP metadata values are strings, so the record is a flat ``str -> str`` dict. Every field is always
present (empty string for "unknown"/"none") so that a reader never has to guess whether a missing key
means "not set" or "written by an older version" -- the latter is what ``schema_version`` is for.
Validation is strict and names the offending field and value, because a wrong annotation or
embodiment silently routes an episode into the wrong training set (docs/architecture.md,
"Partial annotation").
"""

from __future__ import annotations

import math
import re
import secrets
from dataclasses import asdict, dataclass, fields, replace
from datetime import UTC, datetime

from grmg.episodes.labels import validate_label

SCHEMA_VERSION = 1
METADATA_NAME = "episode"

ANNOTATIONS = ("full", "no_text", "no_action")
EMBODIMENTS = ("arm", "hand", "video")
# Embodiments whose /camera/wrist is a real camera; a video's holds black frames (grmg.episodes.video).
WRIST_VIEW = ("arm", "hand")
SOURCES = ("teleop", "expert", "play", "import")

_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")


def new_episode_id() -> str:
    """A sortable, collision-resistant id: UTC timestamp plus 8 random hex digits."""
    return datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ") + "-" + secrets.token_hex(4)


def validate_id(episode_id: str) -> str:
    """Ids become file names, so anything that could escape the folder is refused."""
    if not isinstance(episode_id, str) or "/" in episode_id or "\\" in episode_id or ".." in episode_id:
        raise ValueError(f"episode field 'id' must not contain path separators or '..'; got {episode_id!r}")
    if not _ID_RE.match(episode_id):
        raise ValueError(
            f"episode field 'id' must be 1-128 characters of letters, digits, '_', '-', '.' "
            f"starting with a letter or digit; got {episode_id!r}"
        )
    return episode_id


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class EpisodeMeta:
    """One episode's description. See recordings/README.md for the meaning of every field."""

    id: str
    annotation: str
    embodiment: str
    source: str
    control_hz: float
    instruction: str = ""
    task: str = ""
    variant: str = ""
    seed: int | None = None
    success: bool | None = None
    created: str = ""  # ISO 8601; filled with the current UTC time when empty
    recovered: bool = False
    interrupted: bool = False
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        if not self.created:
            object.__setattr__(self, "created", now_iso())
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the field and value of the first inconsistency."""

        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"episode field {name!r} {why}; got {getattr(self, name)!r}")

        if self.schema_version != SCHEMA_VERSION:
            raise bad("schema_version", f"must be {SCHEMA_VERSION}")
        validate_id(self.id)
        for name, allowed in (("annotation", ANNOTATIONS), ("embodiment", EMBODIMENTS), ("source", SOURCES)):
            if getattr(self, name) not in allowed:
                raise bad(name, f"must be one of {list(allowed)}")
        for name in ("instruction", "task", "variant"):
            if not isinstance(getattr(self, name), str):
                raise bad(name, "must be a string")
        if self.annotation == "no_text" and self.instruction:
            raise bad("instruction", "must be empty for annotation 'no_text'")
        if self.annotation in ("full", "no_action") and not self.instruction.strip():
            raise bad("instruction", f"must be non-empty for annotation {self.annotation!r}")
        if self.instruction:
            try:
                label = validate_label(self.instruction)
            except ValueError as e:
                raise bad("instruction", f"is not a valid label ({e})") from None
            if label != self.instruction:
                raise bad("instruction", "must not start or end with whitespace")
        if self.embodiment == "video" and self.annotation != "no_action":
            raise bad("annotation", "must be 'no_action' for embodiment 'video' (a video has no actions)")
        hz = self.control_hz
        if isinstance(hz, bool) or not isinstance(hz, int | float) or not math.isfinite(hz) or hz <= 0:
            raise bad("control_hz", "must be a positive finite number")
        if self.seed is not None and (isinstance(self.seed, bool) or not isinstance(self.seed, int)):
            raise bad("seed", "must be an int or None")
        if self.success is not None and not isinstance(self.success, bool):
            raise bad("success", "must be True, False or None")
        for name in ("recovered", "interrupted"):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, "must be True or False")
        try:
            datetime.fromisoformat(self.created)
        except (TypeError, ValueError):
            raise bad("created", "must be an ISO 8601 time") from None

    @property
    def has_actions(self) -> bool:
        return self.annotation != "no_action"

    def with_(self, **changes: object) -> EpisodeMeta:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    # --------------------------------------------------------------- MCAP metadata record
    def to_record(self) -> dict[str, str]:
        """Flat ``str -> str`` dict for ``mcap.Writer.add_metadata``; None/unknown -> ""."""
        out: dict[str, str] = {}
        for key, value in asdict(self).items():
            if value is None:
                out[key] = ""
            elif isinstance(value, bool):
                out[key] = "true" if value else "false"
            else:
                out[key] = repr(value) if isinstance(value, float) else str(value)
        return out

    @classmethod
    def from_record(cls, record: dict[str, str]) -> EpisodeMeta:
        """Parse and validate a metadata record; the schema version is checked before anything else."""
        version = record.get("schema_version")
        if version != str(SCHEMA_VERSION):
            raise ValueError(f"episode field 'schema_version' must be {SCHEMA_VERSION}; got {version!r}")
        names = {f.name for f in fields(cls)}
        missing = sorted(names - record.keys())
        if missing:
            raise ValueError(f"episode metadata is missing fields {missing}")
        unknown = sorted(record.keys() - names)
        if unknown:
            raise ValueError(f"episode metadata has unknown fields {unknown}")

        def parse_bool(name: str, allow_none: bool) -> bool | None:
            raw = record[name]
            if raw == "" and allow_none:
                return None
            if raw not in ("true", "false"):
                raise ValueError(f"episode field {name!r} must be 'true' or 'false'; got {raw!r}")
            return raw == "true"

        def parse_num(name: str, kind: type) -> int | float | None:
            raw = record[name]
            if raw == "" and name == "seed":
                return None
            try:
                return kind(raw)
            except ValueError:
                raise ValueError(f"episode field {name!r} must be {kind.__name__}; got {raw!r}") from None

        if not record["created"]:
            raise ValueError("episode field 'created' must be an ISO 8601 time; got ''")
        return cls(
            schema_version=SCHEMA_VERSION,
            id=record["id"],
            instruction=record["instruction"],
            annotation=record["annotation"],
            task=record["task"],
            variant=record["variant"],
            seed=parse_num("seed", int),
            embodiment=record["embodiment"],
            source=record["source"],
            control_hz=parse_num("control_hz", float),
            success=parse_bool("success", allow_none=True),
            created=record["created"],
            recovered=parse_bool("recovered", allow_none=False),
            interrupted=parse_bool("interrupted", allow_none=False),
        )
