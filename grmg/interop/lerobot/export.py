"""Writing a recordings folder's episodes as a LeRobotDataset v3.0 folder.

Only episodes with actions become LeRobot episodes (LeRobot has no action-less episodes); every
frame becomes one data row and one video frame per camera. Episodes without text get the task
string ``NO_TEXT_TASK``. ``image_size`` resizes every camera frame (``grmg.images.resize_square``,
area averaging when shrinking, as our own policy's data loader does) before it is encoded and
counted in the statistics: a policy trained from scratch at 64 px costs a quarter of the 128 px
recordings' pixels, and whoever drives it must resize its observations the same way.

The folder is built under a hidden temporary name beside OUT and renamed to OUT only when complete,
so a killed export never leaves a half-written dataset under OUT; an existing OUT is refused unless
``overwrite``, and even then only when it is a LeRobot dataset (it has ``meta/info.json``) or empty,
so a typo cannot wipe an unrelated folder.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from grmg.episodes import Episode, EpisodeError, EpisodeMeta, read_episode, read_meta
from grmg.episodes.channels import ACTION_DIM, CAMERAS, STORED_STATE_DIM
from grmg.episodes.schema import ANNOTATIONS
from grmg.images import resize_square
from grmg.interop.lerobot import layout
from grmg.interop.lerobot.stats import PixelHistogram, Stats, to_json, vector_stats
from grmg.interop.lerobot.tables import DataFileWriter, data_schema, fixed_lists, write_tasks
from grmg.interop.lerobot.video import VideoFileWriter, VideoSettings, probe

FPS = 10  # our control rate; an episode recorded at another rate is left out


@dataclass(frozen=True)
class ExportConfig:
    """What to export and how. ``None`` selections keep everything."""

    source: Path
    out: Path
    annotations: tuple[str, ...] = ANNOTATIONS
    tasks: tuple[str, ...] | None = None
    variants: tuple[str, ...] | None = None
    overwrite: bool = False
    image_size: int | None = None  # square camera frames of this many pixels; None keeps the recorded size
    video: VideoSettings = field(default_factory=VideoSettings)
    data_file_mb: float = layout.DATA_FILE_MB
    video_file_mb: float = layout.VIDEO_FILE_MB
    chunks_size: int = layout.CHUNKS_SIZE

    def __post_init__(self) -> None:
        if self.image_size is not None and (self.image_size < 2 or self.image_size % 2):
            raise ValueError(f"image size must be an even number of pixels (H.264 in yuv420p), got {self.image_size}")

    def keeps(self, meta: EpisodeMeta) -> bool:
        return (
            meta.annotation in self.annotations
            and (self.tasks is None or meta.task in self.tasks)
            and (self.variants is None or meta.variant in self.variants)
        )


@dataclass
class ExportReport:
    out: Path
    episodes: int = 0
    frames: int = 0
    tasks: int = 0
    left_out: Counter = field(default_factory=Counter)  # reason -> episodes
    bad_files: list[str] = field(default_factory=list)  # "path: why" of files that are not episodes
    source_sizes: dict[str, tuple[int, int]] = field(default_factory=dict)  # camera -> recorded (height, width)
    image_sizes: dict[str, tuple[int, int]] = field(default_factory=dict)  # camera -> exported (height, width)
    wall_s: float = 0.0


class _Closable(Protocol):
    def size_mb(self) -> float: ...
    def close(self) -> None: ...


class _Rolling:
    """Files of one kind (a data table, one camera's video): the next one is opened at an episode
    boundary once the current one has passed ``limit_mb``, numbered into chunks of ``chunks_size``."""

    def __init__(self, open_file: Callable[[int, int], _Closable], limit_mb: float, chunks_size: int) -> None:
        self._open, self._limit, self._chunks_size = open_file, limit_mb, chunks_size
        self._position = -1
        self.file: _Closable | None = None
        self.opened: list[_Closable] = []

    def current(self) -> tuple[_Closable, int, int]:
        if self.file is None or self.file.size_mb() >= self._limit:
            if self.file is not None:
                self.file.close()
            self._position += 1
            self.file = self._open(*layout.chunk_file(self._position, self._chunks_size))
            self.opened.append(self.file)
        return (self.file, *layout.chunk_file(self._position, self._chunks_size))

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None


def _check_out(out: Path, overwrite: bool) -> None:
    if not out.exists():
        return
    if not overwrite:
        raise FileExistsError(f"{out}: already exists; pass --overwrite to replace it")
    if not out.is_dir() or not ((out / layout.INFO_PATH).is_file() or not any(out.iterdir())):
        raise FileExistsError(f"{out}: exists and is not a LeRobot dataset (no {layout.INFO_PATH}); not replacing it")


def _select(config: ExportConfig, report: ExportReport) -> list[Path]:
    if not config.source.is_dir():
        raise FileNotFoundError(f"recordings folder {config.source} does not exist")
    chosen = []
    for path in sorted(config.source.glob("*.mcap")):
        try:
            meta = read_meta(path)
        except EpisodeError as e:
            report.bad_files.append(str(e))
            continue
        if not config.keeps(meta):
            continue
        if not meta.has_actions:
            report.left_out["without actions (no_action)"] += 1
        elif meta.control_hz != FPS:
            report.left_out[f"recorded at a rate other than {FPS} Hz"] += 1
        else:
            chosen.append(path)
    return chosen


def _task_text(meta: EpisodeMeta) -> str:
    return meta.instruction or layout.NO_TEXT_TASK


class _Exporter:
    """The state of one export: open files, tasks seen, episode records and statistics."""

    def __init__(self, config: ExportConfig, root: Path) -> None:
        self.config, self.root = config, root
        self.tasks: dict[str, int] = {}
        self.episodes: list[dict] = []
        self.sources: dict[str, tuple[int, int]] = {}  # camera -> the recorded size (one per camera)
        self.sizes: dict[str, tuple[int, int]] = {}  # camera -> the exported size
        self.vectors: dict[str, list[np.ndarray]] = {
            key: [] for key in (layout.ACTION, layout.STATE, *layout.INDEX_FEATURES)
        }
        self.pixels = {cam: PixelHistogram() for cam in CAMERAS}
        self.frames = 0
        schema = data_schema(ACTION_DIM, STORED_STATE_DIM)
        chunks = config.chunks_size
        self.data = _Rolling(
            lambda c, f: DataFileWriter(layout.data_file(root, c, f), schema), config.data_file_mb, chunks
        )
        self.videos = {cam: _Rolling(self._video_opener(cam), config.video_file_mb, chunks) for cam in CAMERAS}

    def _video_opener(self, cam: str) -> Callable[[int, int], VideoFileWriter]:
        def open_file(chunk: int, file: int) -> VideoFileWriter:
            path = layout.video_file(self.root, layout.CAMERA_KEY[cam], chunk, file)
            return VideoFileWriter(path, self.sizes[cam], FPS, self.config.video)

        return open_file

    def _frames(self, path: Path, episode: Episode) -> dict[str, np.ndarray]:
        """Every camera's frames at the exported size, checking one recorded size per camera."""
        frames = {}
        for cam in CAMERAS:
            images = episode.images[cam]
            size = images.shape[1:3]
            if self.sources.setdefault(cam, size) != size:
                raise ValueError(
                    f"{path}: {cam} camera images are {size[1]}x{size[0]}, earlier episodes' are "
                    f"{self.sources[cam][1]}x{self.sources[cam][0]}; one LeRobot dataset has one image size per camera"
                )
            target = self.config.image_size
            if target is not None and size != (target, target):
                if size[0] != size[1]:
                    raise ValueError(f"{path}: {cam} camera images are {size[1]}x{size[0]}; resizing needs square ones")
                images = np.stack([resize_square(image, target) for image in images])
            self.sizes[cam] = images.shape[1:3]
            frames[cam] = images
        return frames

    def add(self, path: Path, episode: Episode) -> None:
        n, meta = len(episode), episode.meta
        frames = self._frames(path, episode)
        task_index = self.tasks.setdefault(_task_text(meta), len(self.tasks))
        episode_index = len(self.episodes)
        assert episode.actions is not None and episode.states is not None  # selected: has actions, is an arm
        columns = {
            layout.ACTION: episode.actions.astype(np.float32),
            layout.STATE: episode.states.astype(np.float32),
            "timestamp": (np.arange(n) / FPS).astype(np.float32),
            "frame_index": np.arange(n, dtype=np.int64),
            "episode_index": np.full(n, episode_index, dtype=np.int64),
            "index": np.arange(self.frames, self.frames + n, dtype=np.int64),
            "task_index": np.full(n, task_index, dtype=np.int64),
        }
        data, data_chunk, data_file = self.data.current()
        data.add({k: fixed_lists(v) if v.ndim == 2 else pa.array(v) for k, v in columns.items()})
        record = {
            "episode_index": episode_index,
            "tasks": [_task_text(meta)],
            "length": n,
            "data/chunk_index": data_chunk,
            "data/file_index": data_file,
            "dataset_from_index": self.frames,
            "dataset_to_index": self.frames + n,
        }
        stats: dict[str, Stats] = {}
        for cam in CAMERAS:
            video, chunk, file = self.videos[cam].current()
            start = video.frames
            histogram = PixelHistogram()
            for image in frames[cam]:
                video.add(image)
            histogram.add(frames[cam])
            self.pixels[cam].merge(histogram)
            key = layout.CAMERA_KEY[cam]
            record |= {
                f"videos/{key}/chunk_index": chunk,
                f"videos/{key}/file_index": file,
                f"videos/{key}/from_timestamp": start / FPS,
                f"videos/{key}/to_timestamp": video.frames / FPS,
            }
            stats[key] = histogram.stats()
        for key, values in columns.items():
            self.vectors[key].append(values)
            stats[key] = vector_stats(values)
        record |= {f"stats/{key}/{name}": value.tolist() for key, s in stats.items() for name, value in s.items()}
        record |= {
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
        }
        record |= layout.grmg_columns(meta)
        self.episodes.append(record)
        self.frames += n

    def finish(self) -> None:
        self.data.close()
        for rolling in self.videos.values():
            rolling.close()
        write_tasks(self.root / layout.TASKS_PATH, list(self.tasks))
        episodes_path = self.root / layout.EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self.episodes), episodes_path)
        stats = {key: vector_stats(np.concatenate(parts)) for key, parts in self.vectors.items()}
        stats |= {layout.CAMERA_KEY[cam]: histogram.stats() for cam, histogram in self.pixels.items()}
        (self.root / layout.STATS_PATH).write_text(json.dumps(to_json(stats), indent=2) + "\n")
        (self.root / layout.INFO_PATH).write_text(json.dumps(self.info(), indent=2) + "\n")

    def info(self) -> dict:
        features = {
            layout.ACTION: layout.vector_feature(layout.ACTION_NAMES),
            layout.STATE: layout.vector_feature(layout.STATE_NAMES),
        }
        for cam in CAMERAS:
            codec, pix_fmt = probe(self.videos[cam].opened[0].path)
            features[layout.CAMERA_KEY[cam]] = layout.video_feature(self.sizes[cam], FPS, codec, pix_fmt)
        features |= layout.index_features()
        n = len(self.episodes)
        return {
            "codebase_version": layout.CODEBASE_VERSION,
            "robot_type": layout.ROBOT_TYPE,
            "total_episodes": n,
            "total_frames": self.frames,
            "total_tasks": len(self.tasks),
            "chunks_size": self.config.chunks_size,
            "data_files_size_in_mb": self.config.data_file_mb,
            "video_files_size_in_mb": self.config.video_file_mb,
            "fps": FPS,
            "splits": {"train": f"0:{n}"},
            "data_path": layout.DATA_PATH,
            "video_path": layout.VIDEO_PATH,
            "features": features,
        }


def export_lerobot(config: ExportConfig, progress: bool = False) -> ExportReport:
    """Write the selected episodes of ``config.source`` as a LeRobotDataset v3.0 at ``config.out``."""
    start = time.monotonic()
    out = config.out
    _check_out(out, config.overwrite)
    report = ExportReport(out)
    paths = _select(config, report)
    if not paths:
        left = ", ".join(f"{n} {why}" for why, n in report.left_out.items()) or "none matched the selection"
        raise ValueError(f"{config.source}: no episode to export ({left})")
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    try:
        exporter = _Exporter(config, work)
        bar = tqdm(paths, desc="export lerobot", unit="episode", disable=not progress)
        for path in bar:
            exporter.add(path, read_episode(path))
            bar.set_postfix(frames=exporter.frames)
        bar.close()
        exporter.finish()
        _publish(work, out)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    report.episodes, report.frames, report.tasks = len(exporter.episodes), exporter.frames, len(exporter.tasks)
    report.source_sizes, report.image_sizes = dict(exporter.sources), dict(exporter.sizes)
    report.wall_s = time.monotonic() - start
    return report


def _publish(work: Path, out: Path) -> None:
    """Put the finished folder at ``out``; an old one (already checked replaceable) goes only after."""
    if not out.exists():
        work.rename(out)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
    out.rename(old / "dataset")
    work.rename(out)
    shutil.rmtree(old)
