"""One control step in the default layout's entities (grmg/viz/blueprint.py).

Images go out as JPEG (quality 90): a raw 128 px frame is 48 KiB, three of them per step over a chain
of five subtasks would be ~100 MiB per chain; JPEG bytes that are already encoded (recorded
episodes) are logged as they are. The EE path is logged as one segment per step, so the recording
grows linearly and the 3D view, which shows the whole history, draws the path up to the cursor.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from grmg.viz.blueprint import ACTION, CAMERA, EVENTS, GOAL, INSTRUCTION, PROGRESS, TIMELINE, WORLD

ACTION_NAMES = ("dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper")
# Progress series: predicted (rollouts), ground truth (episodes), the bin a goal prompt used (rollouts).
PROGRESS_STYLE = {
    "predicted": rr.SeriesLines(names=["predicted"], colors=[(230, 160, 30)]),
    "true": rr.SeriesLines(names=["ground truth"], colors=[(60, 160, 230)]),
    "prompt": rr.SeriesPoints(names=["goal prompt bin"], colors=[(200, 60, 200)], marker_sizes=[4.0]),
}
BLOCK_RGB = {"red": (220, 40, 40), "green": (40, 180, 60), "blue": (40, 80, 220)}
JPEG_QUALITY = 90


def _image(image: np.ndarray | bytes) -> rr.EncodedImage | rr.Image:
    if isinstance(image, bytes | bytearray | memoryview):
        return rr.EncodedImage(contents=bytes(image), media_type="image/jpeg")
    return rr.Image(np.ascontiguousarray(image)).compress(jpeg_quality=JPEG_QUALITY)


class StepLogger:
    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self._last_ee: np.ndarray | None = None
        self._styled: set[str] = set()  # progress series whose style is logged (only those in use)
        rec.log(ACTION, rr.SeriesLines(names=list(ACTION_NAMES)), static=True)

    def set_step(self, step: int) -> None:
        self.rec.set_time(TIMELINE, sequence=step)

    def camera(self, name: str, image: np.ndarray | bytes) -> None:
        self.rec.log(f"{CAMERA}/{name}", _image(image))

    def goal(self, camera: str, image: np.ndarray | bytes) -> None:
        self.rec.log(f"{GOAL}/{camera}", _image(image))

    def progress(self, value: float, kind: str = "predicted") -> None:
        """``kind``: "predicted", "true" or "prompt" (see PROGRESS_STYLE)."""
        path = f"{PROGRESS}/{kind}"
        if kind not in self._styled:
            self.rec.log(path, PROGRESS_STYLE[kind], static=True)
            self._styled.add(kind)
        self.rec.log(path, rr.Scalars([float(value)]))

    def action(self, action: np.ndarray) -> None:
        self.rec.log(ACTION, rr.Scalars(np.asarray(action, dtype=float)))

    def ee(self, pos: np.ndarray) -> None:
        pos = np.asarray(pos, dtype=np.float32)
        self.rec.log(f"{WORLD}/ee", rr.Points3D([pos], radii=0.012, colors=[(255, 200, 0)]))
        if self._last_ee is not None:
            self.rec.log(f"{WORLD}/ee_path", rr.LineStrips3D([[self._last_ee, pos]], radii=0.003))
        self._last_ee = pos

    def break_path(self) -> None:
        """The next EE position starts a new path (a reset teleports the arm)."""
        self._last_ee = None

    def blocks(self, positions: dict[str, np.ndarray]) -> None:
        names = list(positions)
        colors = [BLOCK_RGB.get(n, (128, 128, 128)) for n in names]
        points = rr.Points3D([positions[n] for n in names], radii=0.02, colors=colors, labels=names)
        self.rec.log(f"{WORLD}/blocks", points)

    def instruction(self, text: str) -> None:
        self.rec.log(INSTRUCTION, rr.TextDocument(text or "(no instruction)"))

    def event(self, text: str, level: str = "INFO") -> None:
        self.rec.log(EVENTS, rr.TextLog(text, level=level))
