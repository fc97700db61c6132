"""Opening a LeRobotDataset v3.0 folder for reading, with every structural check done up front.

``LeRobotFolder.open`` reads the metadata (info, tasks, episodes), the per-episode row counts of
every data file and the frame times of every video file (packets only, nothing decoded) and
checks that they agree, so an import of a bad folder stops before it writes anything, with one
line naming the file and the field: a missing ``meta/info.json``, another ``codebase_version``, a
missing feature or column, an episode whose data rows and video frames differ in number.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from grmg.interop.lerobot import layout
from grmg.interop.lerobot.tables import task_strings_column
from grmg.interop.lerobot.video import VideoFile

EPISODE_COLUMNS = ("episode_index", "length", "data/chunk_index", "data/file_index")
VIDEO_COLUMNS = ("chunk_index", "file_index", "from_timestamp", "to_timestamp")


class LeRobotFormatError(ValueError):
    """A LeRobot folder is not what v3.0 says; the message starts with the file."""

    def __init__(self, path: Path, reason: str) -> None:
        self.path, self.reason = path, reason
        super().__init__(f"{path}: {reason}")


@dataclass(frozen=True)
class Feature:
    key: str
    dtype: str
    shape: tuple[int, ...]
    names: tuple[str, ...] | None


def _read_parquet(path: Path, columns: list[str] | None = None) -> pa.Table:
    if not path.is_file():
        raise LeRobotFormatError(path, "missing")
    try:
        return pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as e:
        raise LeRobotFormatError(path, f"not a readable parquet file ({e})") from None


def _require_columns(path: Path, table_columns: list[str], needed: list[str]) -> None:
    missing = [c for c in needed if c not in table_columns]
    if missing:
        raise LeRobotFormatError(path, f"no column {missing[0]!r}" + (f" (nor {missing[1:]})" if missing[1:] else ""))


class LeRobotFolder:
    """A checked v3.0 dataset: its features, tasks, episode records and where their data lives."""

    def __init__(self, root: Path, info: dict, features: dict[str, Feature], tasks: dict[int, str]) -> None:
        self.root, self.info, self.features, self.tasks = root, info, features, tasks
        self.fps = float(info["fps"])
        self.video_keys = [k for k, f in features.items() if f.dtype == "video"]
        self.episodes: list[dict] = []
        self._table: tuple[Path, pa.Table] | None = None

    # ------------------------------------------------------------------ opening and checks
    @classmethod
    def open(cls, root: str | Path, tolerance_s: float = 1e-4) -> LeRobotFolder:
        root = Path(root)
        if not root.is_dir():
            raise FileNotFoundError(f"LeRobot dataset folder {root} does not exist")
        info_path = root / layout.INFO_PATH
        info = cls._info(info_path)
        features = cls._features(info_path, info)
        folder = cls(root, info, features, cls._tasks(root / layout.TASKS_PATH))
        folder._load_episodes()
        folder._check_data()
        folder._check_videos(tolerance_s)
        return folder

    @staticmethod
    def _info(path: Path) -> dict:
        if not path.is_file():
            raise LeRobotFormatError(path, "missing: not a LeRobotDataset folder")
        try:
            info = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError) as e:
            raise LeRobotFormatError(path, f"not valid JSON ({e})") from None
        if not isinstance(info, dict):
            raise LeRobotFormatError(path, "not a JSON object")
        version = info.get("codebase_version")
        if version != layout.CODEBASE_VERSION:
            raise LeRobotFormatError(
                path, f"field 'codebase_version' is {version!r}; only {layout.CODEBASE_VERSION!r} is read "
                "(LeRobot converts older datasets with its convert_dataset_v21_to_v30)"
            )  # fmt: skip
        fps = info.get("fps")
        if isinstance(fps, bool) or not isinstance(fps, int | float) or not fps > 0:
            raise LeRobotFormatError(path, f"field 'fps' must be a positive number; got {fps!r}")
        for name in ("data_path", "video_path"):
            if not isinstance(info.get(name), str):
                raise LeRobotFormatError(path, f"field {name!r} must be a path template; got {info.get(name)!r}")
        return info

    @staticmethod
    def _features(path: Path, info: dict) -> dict[str, Feature]:
        raw = info.get("features")
        if not isinstance(raw, dict):
            raise LeRobotFormatError(path, "field 'features' is missing or not an object")
        features = {}
        for key, spec in raw.items():
            if not isinstance(spec, dict) or "dtype" not in spec or not isinstance(spec.get("shape"), list):
                raise LeRobotFormatError(path, f"field 'features.{key}' needs 'dtype' and a 'shape' list")
            names = spec.get("names")
            features[key] = Feature(
                key, spec["dtype"], tuple(spec["shape"]), tuple(names) if isinstance(names, list) else None
            )
        for key in layout.INDEX_FEATURES:
            if key not in features:
                raise LeRobotFormatError(path, f"field 'features' has no {key!r} feature")
        if not any(f.dtype == "video" for f in features.values()):
            images = [k for k, f in features.items() if f.dtype == "image"]
            why = f" (its cameras {images} are images inside the parquet files)" if images else ""
            raise LeRobotFormatError(path, f"field 'features' has no camera stored as video (dtype 'video'){why}")
        for key, f in features.items():
            if f.dtype == "video" and (len(f.shape) != 3 or f.shape[2] != 3):
                raise LeRobotFormatError(
                    path, f"field 'features.{key}.shape' must be [height, width, 3]; got {list(f.shape)}"
                )
        return features

    @staticmethod
    def _tasks(path: Path) -> dict[int, str]:
        table = _read_parquet(path)
        strings = task_strings_column(table)
        if strings is None:
            raise LeRobotFormatError(path, "no task strings (neither a pandas index nor a 'task' column)")
        _require_columns(path, table.column_names, ["task_index"])
        return {
            int(i): str(t) for i, t in zip(table["task_index"].to_pylist(), table[strings].to_pylist(), strict=True)
        }

    def _load_episodes(self) -> None:
        files = sorted((self.root / layout.EPISODES_DIR).glob("*/*.parquet"))
        if not files:
            raise LeRobotFormatError(self.root / layout.EPISODES_DIR, "missing: no chunk-*/file-*.parquet")
        needed = [*EPISODE_COLUMNS, *(f"videos/{k}/{c}" for k in self.video_keys for c in VIDEO_COLUMNS)]
        for path in files:
            names = pq.read_schema(path).names if path.is_file() else []
            _require_columns(path, names, needed)
            table = _read_parquet(path, [c for c in names if not c.startswith("stats/")])
            self.episodes += table.to_pylist()
        self.episodes.sort(key=lambda e: e["episode_index"])

    def _check_data(self) -> None:
        """Every data file exists, has the columns of the features, and holds each episode's rows."""
        needed = [k for k, f in self.features.items() if f.dtype not in ("video", "image")]
        counts: dict[Path, dict[int, int]] = {}
        for ep in self.episodes:
            path = self.data_path(ep)
            if path not in counts:
                table = _read_parquet(path, ["episode_index"]) if path.is_file() else None
                if table is None:
                    raise LeRobotFormatError(path, f"missing (episode {ep['episode_index']}'s data file)")
                _require_columns(path, pq.read_schema(path).names, needed)
                values, n = np.unique(table["episode_index"].to_numpy(), return_counts=True)
                counts[path] = dict(zip(values.tolist(), n.tolist(), strict=True))
            rows = counts[path].get(ep["episode_index"], 0)
            if rows != ep["length"]:
                raise LeRobotFormatError(
                    path,
                    f"episode {ep['episode_index']} has {rows} rows; meta/episodes says its length is {ep['length']}",
                )

    def _check_videos(self, tolerance_s: float) -> None:
        """Each episode's span of each video file holds exactly one frame per data row."""
        times: dict[Path, np.ndarray] = {}
        for ep in self.episodes:
            for key in self.video_keys:
                path = self.video_path(ep, key)
                if path not in times:
                    if not path.is_file():
                        raise LeRobotFormatError(path, f"missing (episode {ep['episode_index']}'s {key} video)")
                    video = VideoFile(path)
                    times[path] = video.frame_times()
                    video.close()
                start, end = self.span(ep, key)
                t = times[path]
                frames = int(np.count_nonzero((t >= start - tolerance_s) & (t < end - tolerance_s)))
                if frames != ep["length"]:
                    raise LeRobotFormatError(
                        path,
                        f"episode {ep['episode_index']} has {frames} video frames between from_timestamp {start} and "
                        f"to_timestamp {end} but {ep['length']} data rows",
                    )

    # ------------------------------------------------------------------ access
    def data_path(self, ep: dict) -> Path:
        return self.root / self.info["data_path"].format(
            chunk_index=ep["data/chunk_index"], file_index=ep["data/file_index"]
        )

    def video_path(self, ep: dict, key: str) -> Path:
        chunk, file = ep[f"videos/{key}/chunk_index"], ep[f"videos/{key}/file_index"]
        return self.root / self.info["video_path"].format(video_key=key, chunk_index=chunk, file_index=file)

    def span(self, ep: dict, key: str) -> tuple[float, float]:
        return float(ep[f"videos/{key}/from_timestamp"]), float(ep[f"videos/{key}/to_timestamp"])

    def rows(self, ep: dict) -> dict[str, np.ndarray]:
        """The episode's data rows in frame order: each non-camera feature as an (N, ...) array."""
        path = self.data_path(ep)
        if self._table is None or self._table[0] != path:
            self._table = (path, _read_parquet(path))
        table = self._table[1]
        table = table.filter(pc.equal(table["episode_index"], ep["episode_index"]))
        table = table.sort_by("frame_index")
        out = {}
        for key, f in self.features.items():
            if f.dtype in ("video", "image") or key not in table.column_names:
                continue
            column = table[key].combine_chunks()
            if pa.types.is_fixed_size_list(column.type):
                flat = column.flatten().to_numpy(zero_copy_only=False)
                out[key] = flat.astype(np.float64).reshape(len(column), column.type.list_size)
            elif pa.types.is_list(column.type):
                out[key] = np.array(column.to_pylist(), dtype=np.float64)
            else:
                out[key] = column.to_numpy(zero_copy_only=False)
        return out
