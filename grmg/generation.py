"""Growing a recordings folder with scripted demonstrations and unlabelled play (`grmg data generate`).

Each expert episode is one task from a random reset (``grmg.sim.demos.demonstrate``): the setup
tasks that make it feasible (stacking before unstacking, opening the drawer before placing) run
first and are *not* recorded, so an episode always shows exactly the task its instruction names.
A play episode is the expert chaining several random feasible tasks (``grmg.sim.play.play``) with
no instruction. A *chain* episode set (``chains=True``) is what the evaluation asks of an agent:
from a reset the expert does a CALVIN-style chain of feasible tasks (``sample_chain``), and each
task is written as its own labelled episode (source ``play``) that starts where the previous one
ended, so training sees the mid-chain start states that evaluation chains reach.

Recorded frames are the observation before each action, with the action taken from
it, plus one last frame: the state that the success predicate accepted, with a hold-still action
(zero deltas, the gripper as last commanded), so the goal state is in the episode.

Episode ``i`` gets task ``tasks[i % T]`` and variant ``variants[(i % T + i // T) % V]``: every
block of T episodes holds each task once and spreads them over the variants, and each task visits
every variant in turn, so any N covers tasks and variants as evenly as N allows. Its seed (reset,
expert style, phrasing) derives from ``--seed``, ``i`` and the attempt number only, so the same
``--seed`` regenerates the same episodes (same frames, states, actions and metadata except ``id``
and ``created``). An attempt whose setup is infeasible or whose demonstration fails is not written
(failures are, with ``keep_failures``) and the next seed is tried.

Generating into a folder that already holds episodes of the same ``--seed`` (a second run, or one
that continues an interrupted run or asks for more episodes) does not write them twice: an episode
whose (seed, task, variant, annotation, embodiment, source) is already in the folder is skipped
before it is simulated (counted in ``GenerateReport.skipped``). The key is counted, not just looked
up, because one chain may do the same task twice from the same seed.

An exception or Ctrl-C while an episode is being written discards that episode's partial file: a
generated episode is reproducible from its seed, so a truncated copy has no value. Only a kill
that leaves no chance to clean up leaves a partial, which the recordings folder's recovery handles.
No torch here (docs/architecture.md, "Layers").
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grmg.episodes import EpisodeMeta, EpisodeWriter, list_episodes, new_episode_id
from grmg.episodes.schema import ANNOTATIONS
from grmg.sim.demos import SetupFailed, demonstrate
from grmg.sim.env import EnvConfig, Observation, TabletopEnv
from grmg.sim.expert import ExpertAgent
from grmg.sim.play import play
from grmg.sim.runner import DEFAULT_MAX_STEPS, run_subtask
from grmg.sim.tasks import TASKS, facts_from_world, sample_chain
from grmg.sim.variants import TRAIN_VARIANTS, VARIANTS

ATTEMPTS_PER_EPISODE = 20  # seeds tried for one episode before giving up on its task and variant
MAX_ACTION_NOISE = 0.05  # m per step: the expert's largest step; more noise than that is no demonstration
# What each embodiment may record; the first is its default for expert episodes.
EMBODIMENT_ANNOTATIONS = {"arm": ("full", "no_text", "no_action"), "hand": ("no_action",)}


class GenerationError(RuntimeError):
    """A task could not be demonstrated on a variant within ``ATTEMPTS_PER_EPISODE`` seeds."""


@dataclass(frozen=True)
class GenerateConfig:
    out: Path
    episodes: int
    tasks: tuple[str, ...] = tuple(TASKS)
    variants: tuple[str, ...] = TRAIN_VARIANTS
    annotation: str | None = None  # None: no_action for the hand, no_text for play, full otherwise
    play: bool = False
    play_tasks: int = 6  # tasks chained in one play episode
    chains: bool = False  # each episode index is a chain of ``chain_length`` tasks, one episode per task
    chain_length: int = 5
    embodiment: str = "arm"
    seed: int = 0
    image_size: int = 128
    keep_failures: bool = False
    max_steps: int = DEFAULT_MAX_STEPS  # control steps allowed per task (setup tasks too)
    action_noise: float = 0.0  # m per step added to what the arm executes, not to what is recorded (DART)

    def resolved(self) -> GenerateConfig:
        """A validated copy with the default annotation filled in; ValueError names the bad option."""
        if self.episodes < 1:
            raise ValueError(f"--episodes must be at least 1; got {self.episodes}")
        if self.max_steps < 1:
            raise ValueError(f"--max-steps must be at least 1; got {self.max_steps}")
        if not 16 <= self.image_size <= 1024:
            raise ValueError(f"--image-size must be 16..1024 pixels; got {self.image_size}")
        unknown = [t for t in self.tasks if t not in TASKS]
        if unknown or not self.tasks:
            raise ValueError(f"unknown task(s) {unknown or self.tasks!r}; valid tasks: {', '.join(TASKS)}")
        variants = tuple(v.upper() for v in self.variants)
        bad = [v for v in variants if v not in VARIANTS]
        if bad or not variants:
            raise ValueError(f"unknown variant(s) {bad or variants!r}; valid variants: {', '.join(VARIANTS)}")
        if self.embodiment not in EMBODIMENT_ANNOTATIONS:
            choices = ", ".join(EMBODIMENT_ANNOTATIONS)
            raise ValueError(f"unknown embodiment {self.embodiment!r}; choose one of {choices}")
        if self.chains and (self.play or self.embodiment == "hand"):
            raise ValueError("--chains records labelled arm episodes: it does not combine with --play or the hand")
        if self.action_noise and (self.chains or self.play or self.embodiment == "hand"):
            raise ValueError("--action-noise perturbs single-task arm demonstrations: not --chains, --play or the hand")
        if not 0 <= self.action_noise <= MAX_ACTION_NOISE:
            raise ValueError(f"--action-noise must be 0..{MAX_ACTION_NOISE} m per step; got {self.action_noise}")
        if self.chains and self.chain_length < 1:
            raise ValueError(f"--chain-length must be at least 1; got {self.chain_length}")
        if self.chains and self.tasks != tuple(TASKS):
            raise ValueError("--tasks does not apply to --chains: chains draw whatever tasks are feasible")
        if self.play and self.embodiment == "hand":
            raise ValueError("--play records no text and the hand records no actions: an episode with neither")
        annotation = self.annotation or ("no_text" if self.play else EMBODIMENT_ANNOTATIONS[self.embodiment][0])
        if annotation not in ANNOTATIONS:
            raise ValueError(f"unknown annotation {annotation!r}; choose one of {', '.join(ANNOTATIONS)}")
        if annotation not in EMBODIMENT_ANNOTATIONS[self.embodiment]:
            raise ValueError(
                f"--embodiment {self.embodiment} stores no actions: the annotation must be no_action, not {annotation}"
            )
        if self.play:
            if annotation != "no_text":
                raise ValueError(f"--play episodes are unlabelled: the annotation must be no_text, not {annotation}")
            if self.tasks != tuple(TASKS):
                raise ValueError("--tasks does not apply to --play: play chains whatever tasks are feasible")
            if self.play_tasks < 1:
                raise ValueError(f"--play-tasks must be at least 1; got {self.play_tasks}")
        return dataclasses.replace(self, variants=variants, annotation=annotation)


@dataclass(frozen=True)
class EpisodePlan:
    """What episode ``index`` is, before it is simulated."""

    index: int
    task: str  # "" for play and for chains (their tasks are drawn while simulating)
    variant: str
    seed: int


def episode_seed(base: int, index: int, attempt: int) -> int:
    """A 31-bit seed that depends on nothing but its three inputs (NumPy's SeedSequence is stable)."""
    return int(np.random.SeedSequence([base, index, attempt]).generate_state(1)[0] >> 1)


def plan_episode(config: GenerateConfig, index: int, attempt: int = 0) -> EpisodePlan:
    seed = episode_seed(config.seed, index, attempt)
    if config.play or config.chains:
        return EpisodePlan(index, "", config.variants[index % len(config.variants)], seed)
    n = len(config.tasks)
    variant = config.variants[(index % n + index // n) % len(config.variants)]
    return EpisodePlan(index, config.tasks[index % n], variant, seed)


@dataclass
class Timing:
    """Where generation time goes: rendering, encoding + writing, and everything else (physics, IK,
    the expert), which is the wall time minus the other two."""

    render_s: float = 0.0
    write_s: float = 0.0


@dataclass
class GenerateReport:
    episodes: int = 0
    frames: int = 0
    done: int = 0  # episode indices finished: episodes, or chains with ``chains``
    failures_discarded: int = 0  # demonstrations that failed and were not written
    setups_infeasible: int = 0  # attempts skipped because the task could not be set up
    skipped: int = 0  # episodes already in the folder (same seed, task, variant, ...), not written again
    wall_s: float = 0.0
    timing: Timing = field(default_factory=Timing)
    paths: list[Path] = field(default_factory=list)

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0


EpisodeKey = tuple[int | None, str, str, str, str, str]


def episode_key(meta: EpisodeMeta) -> EpisodeKey:
    """What makes a generated episode the same as another: everything its simulation depends on."""
    return (meta.seed, meta.task, meta.variant, meta.annotation, meta.embodiment, meta.source)


class _Existing:
    """The keys of the episodes a folder held when generation started; `take` consumes one."""

    def __init__(self, folder: Path) -> None:
        entries = list_episodes(folder, recover=False) if folder.is_dir() else []
        self.keys = Counter(episode_key(e.meta) for e in entries if e.meta is not None)

    def take(self, meta: EpisodeMeta) -> bool:
        key = episode_key(meta)
        if self.keys[key] <= 0:
            return False
        self.keys[key] -= 1
        return True


class _Recorder:
    """One episode's writer fed from the expert's step callback, rendering only recorded frames
    (setup steps run without images)."""

    def __init__(self, env: TabletopEnv, writer: EpisodeWriter, timing: Timing) -> None:
        self.env, self.writer, self.timing = env, writer, timing
        self.with_actions = writer.meta.has_actions
        self.last_gripper = 1.0

    def __call__(self, obs: Observation, action: np.ndarray) -> None:
        self._add(obs, np.asarray(action, dtype=float))

    def finish(self) -> None:
        """Add the final state (after the last action) with a hold-still action."""
        self._add(self.env.observe(render=False), np.array([0, 0, 0, 0, 0, 0, self.last_gripper], dtype=float))

    def _add(self, obs: Observation, action: np.ndarray) -> None:
        started = time.perf_counter()
        frame = dataclasses.replace(obs, images=self.env.render())
        rendered = time.perf_counter()
        self.writer.add_frame(frame, action if self.with_actions else None)
        self.timing.render_s += rendered - started
        self.timing.write_s += time.perf_counter() - rendered
        self.last_gripper = float(action[6])


def _meta(config: GenerateConfig, env: TabletopEnv, plan: EpisodePlan, position: int = 0) -> EpisodeMeta:
    """``position``: the task's place in its chain, which picks a different phrasing per task."""
    if config.play or config.annotation == "no_text":
        instruction = ""
    else:
        phrasings = TASKS[plan.task].instructions
        instruction = phrasings[(plan.seed + position) % len(phrasings)]
    return EpisodeMeta(
        id=new_episode_id(),
        annotation=config.annotation or "",
        embodiment=config.embodiment,
        source="play" if config.play or config.chains else "expert",
        control_hz=env.config.control_hz,
        instruction=instruction,
        task=plan.task,
        variant=plan.variant,
        seed=plan.seed,
    )


@contextlib.contextmanager
def _episode(config: GenerateConfig, meta: EpisodeMeta) -> Iterator[EpisodeWriter]:
    """A writer for one attempt whose partial file is discarded by any exception (Ctrl-C included:
    a generated episode is reproducible from its seed, so a truncated copy has no value)."""
    writer = EpisodeWriter(config.out, meta)
    try:
        yield writer
    except BaseException:
        with contextlib.suppress(RuntimeError):  # raised if an interrupted save() had closed it
            writer.discard()
        writer.partial_path.unlink(missing_ok=True)
        raise


def _save(recorder: _Recorder, report: GenerateReport, success: bool | None) -> None:
    """Add the final frame, publish the episode and count it (save time is write time)."""
    recorder.finish()
    started = time.perf_counter()
    report.paths.append(recorder.writer.save(success=success))
    report.timing.write_s += time.perf_counter() - started
    report.frames += recorder.writer.frames
    report.episodes += 1


def _record(
    config: GenerateConfig, env: TabletopEnv, plan: EpisodePlan, report: GenerateReport, existing: _Existing
) -> bool:
    """Simulate and write one attempt; True when an episode was written or is already in the folder."""
    meta = _meta(config, env, plan)
    if existing.take(meta):
        report.skipped += 1
        return True
    try:
        with _episode(config, meta) as writer:
            recorder = _Recorder(env, writer, report.timing)
            if config.play:
                env.reset(plan.seed)
                play(env, config.play_tasks, plan.seed, on_step=recorder, max_steps=config.max_steps)
                success = None
            else:
                task = TASKS[plan.task]
                result = demonstrate(env, task, plan.seed, recorder, config.max_steps, config.action_noise)
                success = result.success
            if success is False and not config.keep_failures:
                writer.discard()
                report.failures_discarded += 1
                return False
            _save(recorder, report, success)
            return True
    except SetupFailed:
        report.setups_infeasible += 1
        return False


def _record_chain(
    config: GenerateConfig, env: TabletopEnv, plan: EpisodePlan, report: GenerateReport, existing: _Existing
) -> bool:
    """One chain from a reset, each successful task written as its own episode; the chain stops
    at the first failed task (that attempt is discarded). A task already in the folder is acted out
    without recording, to reach the next one's start. True when at least one episode was written or
    found already there."""
    env.reset(plan.seed)
    chain = sample_chain(facts_from_world(env.world_state()), np.random.default_rng(plan.seed), config.chain_length)
    agent = ExpertAgent(plan.seed)
    done = 0
    for position, task in enumerate(chain):
        meta = _meta(config, env, dataclasses.replace(plan, task=task.name), position)
        if existing.take(meta):
            if not run_subtask(env, agent, task, max_steps=config.max_steps).success:
                break  # recorded by a run that allowed more steps (--max-steps): the chain ends here now
            report.skipped += 1
            done += 1
            continue
        with _episode(config, meta) as writer:
            recorder = _Recorder(env, writer, report.timing)
            if not run_subtask(env, agent, task, max_steps=config.max_steps, on_step=recorder).success:
                writer.discard()
                report.failures_discarded += 1
                break
            _save(recorder, report, True)
        done += 1
    return done > 0


def generate(config: GenerateConfig, on_episode: Callable[[GenerateReport], None] | None = None) -> GenerateReport:
    """Write ``config.episodes`` episodes into ``config.out``; ``on_episode`` is called after each
    one (progress bars). Raises GenerationError when an episode finds no usable seed."""
    config = config.resolved()
    report = GenerateReport()
    existing = _Existing(Path(config.out))
    envs: dict[str, TabletopEnv] = {}
    started = time.perf_counter()
    try:
        for index in range(config.episodes):
            for attempt in range(ATTEMPTS_PER_EPISODE):
                plan = plan_episode(config, index, attempt)
                if plan.variant not in envs:
                    env_config = EnvConfig(plan.variant, config.image_size, render=False, embodiment=config.embodiment)
                    envs[plan.variant] = TabletopEnv(env_config)
                record = _record_chain if config.chains else _record
                if record(config, envs[plan.variant], plan, report, existing):
                    break
            else:
                raise GenerationError(
                    f"episode {index}: {plan.task or 'play'} on variant {plan.variant} ({config.embodiment}) "
                    f"gave no usable demonstration in {ATTEMPTS_PER_EPISODE} seeds"
                )
            report.done = index + 1
            report.wall_s = time.perf_counter() - started
            if on_episode is not None:
                on_episode(report)
    finally:
        report.wall_s = time.perf_counter() - started
        for env in envs.values():
            env.close()
    return report


PUSH_TASKS = tuple(t for t in TASKS if t.startswith("push_"))
PLACE_TASKS = tuple(t for t in TASKS if t.startswith("place_"))


def policy_recipe(out: Path, seed: int = 1000, image_size: int = 128, scale: float = 1.0) -> list[GenerateConfig]:
    """The shipped policy's training set, at least ~100 demonstrations of every task over A-C: 50
    per task from fresh resets, ~210 evaluation-style chains (~50 more per task, starting where the
    previous task ended, mostly the articulated tasks, stacking and lifting, which chains reach most),
    then more of what chains rarely reach: 45 per push task and 12 per placing task. ``scale``
    shrinks every count (a quick look at the recipe)."""

    def n(count: int) -> int:
        return max(1, round(count * scale))

    def stage(episodes: int, offset: int, **options) -> GenerateConfig:
        return GenerateConfig(out=out, episodes=episodes, seed=seed + offset, image_size=image_size, **options)

    return [
        stage(n(50) * len(TASKS), 0),
        stage(n(210), 1000, chains=True),
        stage(n(45) * len(PUSH_TASKS), 2100, tasks=PUSH_TASKS),
        stage(n(12) * len(PLACE_TASKS), 2200, tasks=PLACE_TASKS),
    ]
