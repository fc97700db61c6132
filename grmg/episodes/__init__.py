"""Episode files: one MCAP file per episode (DESIGN.md "Episode file"; channels in recordings/README.md).

No torch here: the format is read by tools, the workbench and data loaders alike.
"""

from grmg.episodes.errors import EpisodeError
from grmg.episodes.reader import Episode, read_episode, read_meta
from grmg.episodes.recovery import RecoveryResult, recover_folder, recover_partial
from grmg.episodes.schema import SCHEMA_VERSION, EpisodeMeta, new_episode_id, validate_id
from grmg.episodes.writer import EpisodeWriter, WriterConfig

__all__ = [
    "SCHEMA_VERSION",
    "Episode",
    "EpisodeError",
    "EpisodeMeta",
    "EpisodeWriter",
    "RecoveryResult",
    "WriterConfig",
    "new_episode_id",
    "read_episode",
    "read_meta",
    "recover_folder",
    "recover_partial",
    "validate_id",
]
