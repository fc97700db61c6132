"""Episode files: one MCAP file per episode (docs/architecture.md, "Episode files"; channels in
recordings/README.md).

No torch here: the format is read by tools, the workbench and data loaders alike.
"""

from grmg.episodes.errors import EpisodeError
from grmg.episodes.folder import (
    EpisodeEntry,
    episode_path,
    list_episodes,
    list_trash,
    open_folder,
    relabel,
    restore,
    trash,
    validate_label,
    verify_folder,
)
from grmg.episodes.reader import Episode, read_episode, read_meta
from grmg.episodes.recovery import RecoveryResult, recover_folder, recover_partial
from grmg.episodes.schema import SCHEMA_VERSION, EpisodeMeta, new_episode_id, validate_id
from grmg.episodes.video import import_video
from grmg.episodes.writer import EpisodeWriter, WriterConfig

__all__ = [
    "SCHEMA_VERSION",
    "Episode",
    "EpisodeEntry",
    "EpisodeError",
    "EpisodeMeta",
    "EpisodeWriter",
    "RecoveryResult",
    "WriterConfig",
    "episode_path",
    "import_video",
    "list_episodes",
    "list_trash",
    "new_episode_id",
    "open_folder",
    "read_episode",
    "read_meta",
    "recover_folder",
    "recover_partial",
    "relabel",
    "restore",
    "trash",
    "validate_id",
    "validate_label",
    "verify_folder",
]
