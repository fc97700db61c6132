"""Policy samples (docs/architecture.md, "Policy"): windows of ``h`` steps from every episode with actions
(or, with ``use_actions=False``, the video stage's: every episode with frames).

Per window step ``t`` (episode frame ``s + t``) a sample holds both cameras, the raw state, the
action chunk ``a[s+t : s+t+k]``, the frames ``s+t+3`` that the future-image head predicts, and the
progress ``(s+t+1)/N``. The goal image is a real static frame ``u`` steps after the window's last
frame, ``u`` drawn uniformly from 1-25 (clamped to the episode end), as in GR-MG's training, and
drawn afresh every time the window is served (from the global NumPy generator that the trainer
seeds per stream position), so each epoch pairs a window with another goal. With ``goal_dropout`` p,
a share p of the windows get their anchor frame itself as the goal instead, which says nothing about
the future: a real future frame shows the gripper at the block it is about to take, so a policy
trained only on those reads where to go off the goal image and is lost with a generated goal, which
mostly resembles the current frame; these windows make it find the block from the instruction and
the scene.

With ``truncate`` (the default) each sample keeps only its first ``T`` steps, ``T`` uniform in
1..h, and anchors the goal to step ``T-1`` (episode frame ``anchor``): the steps after it are
switched off by the masks. The
agent asks for an action at history position ``T-1`` with a goal 1-7 steps ahead whenever a subtask
is younger than h steps; without truncation position ``j`` only ever saw goals at least ``h-j``
steps ahead, so that input was never trained.

Windows start at ``0 .. N-h`` (one window when the episode is shorter than ``h``), so every step is
seen at every history length up to ``h``; the causal model needs no windows that begin before the
episode. Anything that would lie past the end (steps of a short episode, chunk entries, future
frames) is filled by repeating the last frame/zeros and switched off by its mask, so a loss never
learns from padding. Progress is masked on ``play`` episodes: they chain several tasks, so the
fraction of the episode elapsed is not the progress of any one of them.

Video samples (``use_actions=False``, ``grmg train policy --stage video``) come from every episode,
``no_action`` ones and hand or imported videos included, and are the same windows with the robot
taken out: the state is a constant (a motionless arm at the origin, gripper closed, whose relative
state is what every window's first step has, so the state token carries nothing), the actions are
zeros and ``action_mask`` is all False, which switches the action and KL terms of the loss off. An
episode's real actions, where it has them, are not served at all. What remains to learn is what
needs no actions: the future frames from the cameras and progress from the frame index. An imported
video has no wrist camera (its wrist channel is black), so ``future_wrist_mask`` switches the wrist
frames' loss off for it; ``future_static_mask`` keeps the static camera's.

Each step also carries its next keypose, ``keypose`` (h, 3): the world-frame EE position at the next
step where the gripper command changes (where the fingers close on a block or a handle, or open to
let it go), or at the episode's last step when the command no longer changes. Unlike the actions,
which are a few centimetres per step, it is where the arm is going, so a head that predicts it
(``PolicyConfig.w_keypose``) is told by a centimetre-scale target where the instructed object is.
Video samples' keyposes are zeros, switched off with their actions. ``keypose_jitter`` (3,) standard
normals, drawn like the cVAE noise below, perturb the keypose that a ``keypose_input`` policy is
given in training, so it learns to go to an estimate that is off by about a centimetre. ``command``
(h,) is the gripper command whose phase that keypose belongs to, the one a locator is told: the
step's own, or with ``keypose_phase="continued"`` the one it continues (then the step that changes
the command sees where it changes it, as the agent's latched keypose shows it there).

Each sample also carries its cVAE posterior noise, ``latent_noise`` (h, latent) standard normals
drawn from NumPy's global generator, which the trainer's ``PositionDataset`` seeds from the sample's
stream position: the noise then belongs to the sample, not to the rank that happens to process it,
so a DDP run computes exactly what one process computes on the same global batch.

States are returned raw (world frame); expressing them relative to the window's first step is the
policy's input transform (``grmg.policy``), kept there so training and inference share one code path.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from torch.utils.data import Dataset

from grmg.datasets.frames import EpisodeData, load_folder
from grmg.datasets.goalgen_dataset import chw
from grmg.datasets.selection import WITH_ACTIONS, Selection
from grmg.episodes.channels import ACTION_DIM, STORED_STATE_DIM
from grmg.episodes.schema import ANNOTATIONS, WRIST_VIEW
from grmg.sim.cameras import CAMERAS

# The video samples' state: EE at the origin, identity orientation (w, x, y, z), gripper closed, joints 0.
STILL_STATE = np.zeros(STORED_STATE_DIM, dtype=np.float32)
STILL_STATE[3] = 1.0


# Which gripper phase a step's keypose and command belong to (PolicyConfig.keypose_phase says why).
KEYPOSE_PHASES = ("own", "continued")


@dataclass(frozen=True)
class PolicyDataConfig:
    image_size: int = 64
    history: int = 10  # h
    chunk: int = 5  # k
    future_offset: int = 3  # the future-image head predicts frame t+3
    goal_range: tuple[int, int] = (1, 25)  # goal frame this many steps after the window, inclusive
    latent: int = 32  # size of the cVAE noise each sample carries
    use_actions: bool = True  # False: video samples (above)
    truncate: bool = True  # keep a random prefix of 1..h steps and anchor the goal to its last step
    goal_dropout: float = 0.0  # chance that a window's goal is its anchor frame itself (no future in it)
    keypose_phase: str = "own"  # or "continued": see PolicyConfig.keypose_phase and `next_keyposes`

    def __post_init__(self) -> None:
        if self.history < 1 or self.chunk < 1 or self.latent < 1 or self.future_offset < 0:
            raise ValueError(f"history, chunk and latent must be >= 1 and future_offset >= 0; got {self}")
        lo, hi = self.goal_range
        if not 1 <= lo <= hi:
            raise ValueError(f"goal_range must satisfy 1 <= lo <= hi; got {self.goal_range}")
        if not 0 <= self.goal_dropout <= 1:
            raise ValueError(f"goal_dropout must be in 0..1; got {self.goal_dropout}")
        if self.keypose_phase not in KEYPOSE_PHASES:
            raise ValueError(f"keypose_phase must be one of {KEYPOSE_PHASES}; got {self.keypose_phase!r}")


def next_keyposes(actions: np.ndarray, states: np.ndarray, continued: bool = False) -> np.ndarray:
    """(N, 7) actions and (N, 15) states -> (N, 3): per step t, the EE position at the first step u > t
    whose gripper command differs from step t's, or at the last step when none does. ``continued``:
    the first step u >= t whose command differs from step t-1's (the command t continues; step 0
    continues its own), so a step that changes the command gets its own position, where it changes."""
    closed = actions[:, 6] < 0.5
    changes = np.flatnonzero(closed[1:] != closed[:-1]) + 1  # steps whose command differs from the previous
    following = np.searchsorted(changes, np.arange(len(actions)), side="left" if continued else "right")
    at = np.append(changes, len(actions) - 1)[following]
    return states[at, :3].astype(np.float32)


def continued_commands(actions: np.ndarray) -> np.ndarray:
    """(N, 7) actions -> (N,): the gripper command each step continues, the previous step's (step 0's own)."""
    return np.concatenate([actions[:1, 6], actions[:-1, 6]]).astype(np.float32)


class PolicyDataset(Dataset):
    def __init__(
        self,
        episodes: list[EpisodeData],
        config: PolicyDataConfig = PolicyDataConfig(),
        skipped: list[tuple[Path, str]] | None = None,
    ) -> None:
        no_actions = [e.meta.id for e in episodes if e.actions is None or e.states is None]
        if no_actions and config.use_actions:
            raise ValueError(f"policy training needs actions and states; episodes without: {no_actions[:5]}")
        self.episodes = episodes
        self.config = config
        self.skipped = skipped or []  # unreadable files of the folder, for the caller to report
        h = config.history
        continued = config.keypose_phase == "continued"
        acted = episodes if config.use_actions else []
        # Each step's next keypose and the command whose phase it belongs to (which a locator is told),
        # per episode: computed once, served with every window (action samples only).
        self.keyposes = [next_keyposes(ep.actions, ep.states, continued) for ep in acted]
        self.commands = [continued_commands(ep.actions) if continued else ep.actions[:, 6] for ep in acted]
        self.index = np.array(
            [(e, s) for e, ep in enumerate(episodes) for s in range(max(1, ep.length - h + 1))], dtype=np.int64
        )

    @classmethod
    def from_folder(
        cls,
        folder: str | Path,
        selection: Selection | None = None,
        config: PolicyDataConfig = PolicyDataConfig(),
        cache_dir: str | Path | None = None,
        progress: bool = False,
    ) -> PolicyDataset:
        """Every selected episode with actions (with frames, for video samples); ``cache_dir`` None
        decodes JPEGs on every access."""
        selection = selection or Selection()
        allowed = WITH_ACTIONS if config.use_actions else ANNOTATIONS
        episodes, skipped = load_folder(folder, selection, allowed, config.image_size, CAMERAS, cache_dir, progress)
        return cls(episodes, config, skipped)

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict:
        cfg = self.config
        e, s = (int(x) for x in self.index[i])
        ep = self.episodes[e]
        n, h, k, f = ep.length, cfg.history, cfg.chunk, cfg.future_offset
        steps = s + np.arange(h)
        kept = int(np.random.randint(1, h + 1)) if cfg.truncate else h
        step_mask = (steps < n) & (np.arange(h) < kept)
        last = min(s + kept - 1, n - 1)
        # One fetch per camera covers the window and its future frames (they overlap).
        span = np.minimum(np.arange(s, s + h + f), n - 1)
        sample: dict = {}
        for cam in CAMERAS:
            frames = chw(ep.frames.get(cam, span))
            sample[cam] = frames[:h]
            sample[f"future_{cam}"] = frames[f : f + h]
        chunk_steps = steps[:, None] + np.arange(k)[None, :]
        if cfg.use_actions:
            assert ep.actions is not None and ep.states is not None
            action_mask = (chunk_steps < n) & step_mask[:, None]
            actions = ep.actions[np.minimum(chunk_steps, n - 1)] * action_mask[..., None]
            states = ep.states[np.minimum(steps, n - 1)]
            keypose = self.keyposes[e][np.minimum(steps, n - 1)]
            command = self.commands[e][np.minimum(steps, n - 1)] * action_mask[:, 0]
        else:
            action_mask = np.zeros((h, k), dtype=bool)
            actions = np.zeros((h, k, ACTION_DIM), dtype=np.float32)
            states = np.tile(STILL_STATE, (h, 1))
            keypose = np.zeros((h, 3), dtype=np.float32)
            command = np.zeros(h, dtype=np.float32)
        future_mask = step_mask & (steps + f < n)
        lo, hi = cfg.goal_range
        goal_at = min(last + int(np.random.randint(lo, hi + 1)), n - 1)
        if cfg.goal_dropout and np.random.random() < cfg.goal_dropout:
            goal_at = last
        sample.update(
            states=states,
            keypose=keypose,
            command=command.astype(np.float32),
            actions=actions.astype(np.float32),
            action_mask=action_mask,
            step_mask=step_mask,
            progress=((np.minimum(steps, n - 1) + 1) / n).astype(np.float32),
            progress_mask=step_mask & (ep.meta.source != "play"),
            future_static_mask=future_mask,
            future_wrist_mask=future_mask & (ep.meta.embodiment in WRIST_VIEW),
            goal=chw(ep.frames.get("static", np.array([goal_at]))[0]),
            latent_noise=np.random.standard_normal((h, cfg.latent)).astype(np.float32),
            keypose_jitter=np.random.standard_normal(3).astype(np.float32),
            instruction=ep.meta.instruction,
            episode=ep.meta.id,
            start=s,
            goal_frame=goal_at,
            anchor=last,
        )
        return sample
