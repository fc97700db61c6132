"""Camera streams as the mp4 files of a LeRobotDataset, written and read with PyAV.

Writing: H.264 (``libx264``, in PyAV's wheels) in yuv420p, which every FFmpeg build decodes, so
both of LeRobot's decoders (torchcodec over the system FFmpeg, and PyAV) read it. Frame ``i`` of a
file has pts ``i`` in a 1/fps time base, so its time is exactly ``i / fps``: LeRobot finds a frame
by its timestamp within 0.1 ms (torchcodec even by ``round(t * fps)``), so times must be exact. No
B-frames (decode order is display order, no edit list) and a keyframe every ``gop`` frames, so a
random frame costs at most ``gop`` decodes.

Reading: the times of every frame come from demuxing packets alone (no decoding), which is how a
folder is checked before anything is written; frames of one episode are decoded after a seek to
its start.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np


@dataclass(frozen=True)
class VideoSettings:
    codec: str = "libx264"
    pix_fmt: str = "yuv420p"
    crf: int = 18  # x264 quality: 18 is visually lossless for these small camera images
    gop: int = 10  # frames between keyframes (1 s at 10 Hz)


class VideoFileWriter:
    """One mp4 file of consecutive episodes' frames; frame ``i`` is shown at ``i / fps`` seconds."""

    def __init__(self, path: Path, size: tuple[int, int], fps: int, settings: VideoSettings) -> None:
        height, width = size
        if height % 2 or width % 2:
            raise ValueError(f"{path}: camera images are {width}x{height}; {settings.pix_fmt} video needs even sizes")
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._time_base = Fraction(1, fps)
        self._container = av.open(str(path), "w")
        options = {"crf": str(settings.crf), "g": str(settings.gop), "bf": "0"}
        self._stream = self._container.add_stream(settings.codec, rate=fps, options=options)
        self._stream.width, self._stream.height, self._stream.pix_fmt = width, height, settings.pix_fmt
        self._stream.codec_context.time_base = self._time_base
        self.frames = 0

    def add(self, image: np.ndarray) -> None:
        """Append one RGB (H, W, 3) uint8 frame."""
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
        frame.pts, frame.time_base = self.frames, self._time_base
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def size_mb(self) -> float:
        """Bytes written so far (the muxer writes packets as they come), in MiB."""
        return self.path.stat().st_size / 2**20

    def close(self) -> None:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()


def probe(path: Path) -> tuple[str, str]:
    """(codec, pixel format) as a reader sees them: what info.json records for the camera."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        return stream.codec_context.codec.canonical_name, stream.codec_context.pix_fmt


class VideoFile:
    """A video file opened for reading its first video stream."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self._container = av.open(str(path))
        except (av.error.FFmpegError, OSError) as e:
            raise ValueError(f"{path}: not a readable video ({e})") from None
        if not self._container.streams.video:
            self._container.close()
            raise ValueError(f"{path}: has no video stream")
        self._stream = self._container.streams.video[0]

    def frame_times(self) -> np.ndarray:
        """The time in seconds of every frame, sorted, read from the packets without decoding."""
        self._container.seek(0)
        tb = self._stream.time_base
        times = [float(p.pts * tb) for p in self._container.demux(self._stream) if p.pts is not None and p.size]
        return np.sort(np.array(times, dtype=np.float64))

    def frames(self, start_s: float, end_s: float, tolerance_s: float) -> Iterator[tuple[float, np.ndarray]]:
        """(time, RGB frame) for every frame shown in [start_s, end_s), with ``tolerance_s`` slack
        for times written as rounded floats."""
        tb = self._stream.time_base
        self._container.seek(max(int(start_s / tb), 0), stream=self._stream, backward=True, any_frame=False)
        for frame in self._container.decode(self._stream):
            t = float(frame.pts * tb)
            if t < start_s - tolerance_s:
                continue
            if t >= end_s - tolerance_s:
                return
            yield t, frame.to_ndarray(format="rgb24")

    def close(self) -> None:
        self._container.close()
