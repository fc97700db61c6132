"""A recorded episode in the rollout layout (``grmg viz EPISODE.mcap``).

What the agent would be shown or would predict is replaced by what the episode knows: the goal image
by the true static frame N steps ahead (clamped to the last frame, as the goal generator's training
target is), the predicted progress by the ground truth (t + 1) / length. Camera frames are logged as
the very JPEG bytes the file holds (no decode and re-encode).
"""

from __future__ import annotations

from grmg.episodes.reader import Episode
from grmg.viz.logger import StepLogger


def describe(episode: Episode) -> str:
    m = episode.meta
    parts = [f"episode {m.id}", f"annotation {m.annotation}", f"source {m.source}", f"embodiment {m.embodiment}"]
    parts += [f"task {m.task}"] if m.task else []
    parts += [f"variant {m.variant}"] if m.variant else []
    parts += [f"seed {m.seed}"] if m.seed is not None else []
    return ", ".join(parts) + f", {len(episode)} steps"


def log_episode(log: StepLogger, episode: Episode, goal_offset: int) -> None:
    """Log every step of ``episode`` (read with ``decode_images=False``, or decoded) on ``log``."""
    if goal_offset < 0:
        raise ValueError(f"goal offset N must be >= 0, got {goal_offset}")
    n, m = len(episode), episode.meta
    frames = episode.jpegs or episode.images
    positions = episode.ee_poses[:, :3] if episode.ee_poses is not None else None
    log.set_step(0)
    log.instruction(m.instruction)
    log.event(describe(episode))
    for t in range(n):
        log.set_step(t)
        for cam, images in frames.items():
            log.camera(cam, images[t])
        if "static" in frames:
            log.goal("static", frames["static"][min(t + goal_offset, n - 1)])
        log.progress((t + 1) / n, kind="true")
        if episode.actions is not None:
            log.action(episode.actions[t])
        if positions is not None:
            log.ee(positions[t])
    outcome = {True: "succeeded", False: "failed", None: "no success recorded"}[m.success]
    log.event(f"end of episode: {outcome}", level="INFO" if m.success is not False else "WARN")
