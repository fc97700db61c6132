"""Importing a video (or a folder of images) as a text-labelled ``no_action`` episode.

Such episodes stand in for the human videos GR-MG's goal generator learns from: camera frames and an
instruction, no robot state, no actions (embodiment ``video``, source ``import``). Every frame is
centre-cropped to a square and resized to ``image_size`` so it looks like our cameras. The episode
format asks for both cameras on every step; a video has no wrist view, so ``/camera/wrist`` holds a
black frame of the same size: unmistakable in a viewer, a few hundred bytes a frame, and never learnt
from (the goal generator reads only the static camera, and the policy's video stage masks a video's
wrist frames out of its loss, ``WRIST_VIEW`` in the schema). Frames go through ``EpisodeWriter``,
so an import killed half-way leaves a partial that the next open of the folder recovers, and a
failed import is discarded, never published.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from grmg.episodes.image_header import check_pixels, header_size
from grmg.episodes.labels import validate_label
from grmg.episodes.schema import EpisodeMeta, new_episode_id
from grmg.episodes.writer import EpisodeWriter

VIDEO_EXTENSIONS = (".mp4", ".webm", ".avi")
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")
IMAGE_FOLDER_HZ = 10.0  # the default control rate; an image folder says nothing about time


@dataclass(frozen=True)
class VideoFrame:
    """Images only: for a ``video`` episode the codec reads nothing else from an observation."""

    images: dict[str, np.ndarray]


def square(image: np.ndarray, size: int) -> np.ndarray:
    """Centre crop to the largest square, then resize to ``size`` x ``size`` (area filter when shrinking)."""
    h, w = image.shape[:2]
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    crop = image[top : top + side, left : left + side]
    interpolation = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
    return np.ascontiguousarray(cv2.resize(crop, (size, size), interpolation=interpolation))


def _natural_key(path: Path) -> list:
    """frame2.png before frame10.png: digit runs compare as numbers."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", path.name)]


def image_files(folder: Path) -> list[Path]:
    """The images of a frame folder in name order; any other visible entry is an error, because
    silently skipping a ``.bmp`` or a sub-folder would silently drop frames."""
    files, others = [], []
    for entry in folder.iterdir():
        if entry.name.startswith("."):
            continue
        (files if entry.is_file() and entry.suffix.lower() in IMAGE_EXTENSIONS else others).append(entry)
    if others:
        names = ", ".join(sorted(p.name for p in others)[:5])
        raise ValueError(f"{folder}: only {'/'.join(IMAGE_EXTENSIONS)} images may be in an image folder; found {names}")
    if not files:
        raise ValueError(f"{folder}: no images ({'/'.join(IMAGE_EXTENSIONS)}) in this folder")
    return sorted(files, key=_natural_key)


def _read_images(files: list[Path]) -> Iterator[np.ndarray]:
    for path in files:
        size = header_size(path)
        if size is not None:
            check_pixels(path, *size)  # before decoding: the header may promise gigabytes
        try:
            bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        except cv2.error as e:  # OpenCV's own limits, for a header we could not read
            raise ValueError(f"{path}: cannot decode this image ({str(e).strip().splitlines()[-1]})") from None
        if bgr is None:
            raise ValueError(f"{path}: cannot decode this image")
        yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _open_video(path: Path) -> tuple[cv2.VideoCapture, float]:
    if path.suffix.lower() not in VIDEO_EXTENSIONS:
        raise ValueError(f"{path}: not a supported video ({', '.join(VIDEO_EXTENSIONS)}) or a folder of images")
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise ValueError(f"{path}: OpenCV cannot open this video (corrupt, or a codec it lacks)")
    try:
        check_pixels(path, int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    except ValueError:
        capture.release()
        raise
    return capture, float(capture.get(cv2.CAP_PROP_FPS))


def _read_video(capture: cv2.VideoCapture) -> Iterator[np.ndarray]:
    try:
        while True:
            ok, bgr = capture.read()
            if not ok:
                return
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    finally:
        capture.release()


def _subsample(frames: Iterator[np.ndarray], source_hz: float, target_hz: float) -> Iterator[np.ndarray]:
    """Keep the source frame nearest to each time k / target_hz."""
    ratio = source_hz / target_hz
    next_keep = 0
    for i, frame in enumerate(frames):
        if i == round(next_keep * ratio):
            yield frame
            next_keep += 1


def _rate(value: float, what: str, source: Path) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{source}: {what} must be a positive number of frames per second; got {value!r}")
    return float(value)


def import_video(
    source: Path,
    text: str,
    out_folder: Path,
    *,
    image_size: int = 128,
    fps: float | None = None,
    max_hz: float | None = None,
    task: str = "",
    variant: str = "",
    progress: bool = False,
) -> Path:
    """Write ``source`` (an mp4/webm/avi file, or a folder of png/jpg images in name order) as a new
    ``no_action`` episode in ``out_folder``; returns the episode's path.

    ``control_hz`` is ``fps`` if given, else the video's own frame rate (10 for image folders). With
    ``max_hz`` a faster source is subsampled to that rate (the nearest frame to each step is kept).
    """
    source = Path(source)
    label = validate_label(text)
    if isinstance(image_size, bool) or not isinstance(image_size, int) or image_size < 8:
        raise ValueError(f"image_size must be an integer of at least 8 pixels; got {image_size!r}")
    if source.is_dir():
        frames = _read_images(image_files(source))
        hz = _rate(fps if fps is not None else IMAGE_FOLDER_HZ, "fps", source)
    elif source.is_file():
        capture, reported = _open_video(source)
        frames = _read_video(capture)
        if fps is None and not (math.isfinite(reported) and 0 < reported <= 1000):
            capture.release()
            raise ValueError(f"{source}: the video does not say its frame rate (got {reported}); pass fps")
        hz = _rate(fps if fps is not None else reported, "fps", source)
    else:
        raise FileNotFoundError(f"{source}: no such file or folder")
    if max_hz is not None and _rate(max_hz, "max_hz", source) < hz:
        frames, hz = _subsample(frames, hz, float(max_hz)), float(max_hz)
    first = next(frames, None)
    if first is None:
        raise ValueError(f"{source}: no frame could be decoded (an empty or unreadable video)")

    meta = EpisodeMeta(
        id=new_episode_id(),
        annotation="no_action",
        embodiment="video",
        source="import",
        control_hz=hz,
        instruction=label,
        task=task,
        variant=variant,
    )
    black = np.zeros((image_size, image_size, 3), np.uint8)
    writer = EpisodeWriter(out_folder, meta)
    try:
        bar = tqdm(desc=f"import {source.name}", unit="frame", disable=not progress)
        for frame in itertools.chain([first], frames):
            writer.add_frame(VideoFrame({"static": square(frame, image_size), "wrist": black}))
            bar.update()
        bar.close()
    except BaseException:
        writer.discard()  # a half-imported video is not an episode; the source file is untouched
        raise
    return writer.save(success=None)
