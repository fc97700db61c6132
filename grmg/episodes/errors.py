"""The one error type the episode format raises about a file on disk.

Callers (dataset loaders, the CLI, the recovery pass) need to tell "this file is not a usable
episode" apart from programming errors, and a person reading the log needs to know *which* file and
*why*, so every message starts with the path.
"""

from __future__ import annotations

from pathlib import Path


class EpisodeError(ValueError):
    """A file is not a readable episode: not MCAP, truncated, wrong schema version, missing channel, ..."""

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")
