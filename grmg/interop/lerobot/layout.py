"""The LeRobotDataset v3.0 folder layout, and how our episode fields map onto its features.

A v3.0 dataset packs many episodes into few files: ``data/chunk-CCC/file-FFF.parquet`` holds the
rows (one per frame) of consecutive episodes, ``videos/<camera key>/chunk-CCC/file-FFF.mp4`` their
frames back to back, and ``meta/episodes/...parquet`` says where each episode lives (rows
``dataset_from_index..dataset_to_index``, seconds ``from_timestamp..to_timestamp`` of each video
file). A chunk holds at most ``chunks_size`` files; a new file starts when the current one passes
``data_files_size_in_mb`` / ``video_files_size_in_mb``. Everything here is plain data: the writer
(``export.py``) and the reader (``dataset.py``) share it so they cannot disagree on a name.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the command line reads these constants for its help without loading grmg.episodes
    from grmg.episodes.schema import EpisodeMeta

CODEBASE_VERSION = "v3.0"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_DIR = "meta/episodes"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH = EPISODES_DIR + "/" + CHUNK_FILE + ".parquet"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"

CHUNKS_SIZE = 1000  # files per chunk folder (LeRobot's default)
DATA_FILE_MB = 100  # a data parquet file is closed once it passes this (LeRobot's default)
VIDEO_FILE_MB = 200  # the same for a video file

ACTION = "action"
STATE = "observation.state"
CAMERA_KEY = {"static": "observation.images.static", "wrist": "observation.images.wrist"}
# Every LeRobot dataset has these per-frame columns besides its own features.
INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")

ACTION_NAMES = ("dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper")
STATE_NAMES = (
    "ee_x", "ee_y", "ee_z", "ee_qw", "ee_qx", "ee_qy", "ee_qz", "gripper_width",
    *(f"joint_{i}" for i in range(1, 8)),
)  # fmt: skip
# The task string of an episode without an instruction (annotation no_text): LeRobot gives every
# frame a task, and an empty string reads as "the instruction was lost". Import maps it (and "")
# back to no_text.
NO_TEXT_TASK = "(no instruction)"
ROBOT_TYPE = "grmg_tabletop_arm"

# Columns of our own in meta/episodes (LeRobot keeps unknown episode columns as they are): what an
# import needs to give an episode back its benchmark task, scene variant, body, seed and success.
GRMG_PREFIX = "grmg/"


def grmg_columns(meta: EpisodeMeta) -> dict[str, str]:
    """The ``grmg/...`` episode columns of one episode, all strings ("" for unknown)."""
    return {
        GRMG_PREFIX + "id": meta.id,
        GRMG_PREFIX + "task": meta.task,
        GRMG_PREFIX + "variant": meta.variant,
        GRMG_PREFIX + "embodiment": meta.embodiment,
        GRMG_PREFIX + "seed": "" if meta.seed is None else str(meta.seed),
        GRMG_PREFIX + "success": "" if meta.success is None else str(meta.success).lower(),
    }


def chunk_file(position: int, chunks_size: int = CHUNKS_SIZE) -> tuple[int, int]:
    """The (chunk_index, file_index) of the ``position``-th file of a kind (0, 1, 2, ...)."""
    return divmod(position, chunks_size)


def data_file(root: Path, chunk_index: int, file_index: int) -> Path:
    return root / DATA_PATH.format(chunk_index=chunk_index, file_index=file_index)


def video_file(root: Path, video_key: str, chunk_index: int, file_index: int) -> Path:
    return root / VIDEO_PATH.format(video_key=video_key, chunk_index=chunk_index, file_index=file_index)


def vector_feature(names: tuple[str, ...]) -> dict:
    return {"dtype": "float32", "shape": [len(names)], "names": list(names)}


def index_features() -> dict[str, dict]:
    """The per-frame bookkeeping features, typed as LeRobot types them."""
    dtypes = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64"}
    return {name: {"dtype": dtypes.get(name, "int64"), "shape": [1], "names": None} for name in INDEX_FEATURES}


def video_feature(size: tuple[int, int], fps: int, codec: str, pix_fmt: str) -> dict:
    """A camera stored as video; ``info`` is what LeRobot itself reads from the first file."""
    height, width = size
    return {
        "dtype": "video",
        "shape": [height, width, 3],
        "names": ["height", "width", "channels"],
        "info": {
            "video.height": height,
            "video.width": width,
            "video.codec": codec,
            "video.pix_fmt": pix_fmt,
            "video.is_depth_map": False,
            "video.fps": fps,
            "video.channels": 3,
            "has_audio": False,
        },
    }
