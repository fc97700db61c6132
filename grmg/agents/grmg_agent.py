"""The closed-loop GR-MG agent: a goal generator and a policy behind the evaluation harness's
:class:`grmg.sim.runner.Agent` interface (docs/architecture.md, "GR-MG facts the code keeps").

Per subtask: the history is cleared and progress starts at 0; at step 0 and then every n steps the
goal image is generated from the current static image, the instruction and the progress (the
policy's latest prediction, floored to its bin by the goal generator's prompt), n < N so that a goal
is replaced before the robot could have reached it; every step the policy sees the last h
observations, the instruction and the latest goal, and returns a chunk of k actions and a progress
value; the first action is executed (or, optionally, the temporal ensemble of the overlapping chunks).

A policy conditioned on a keypose (``keypose_input``) is asked for its own estimate of where the
gripper command next changes at the first step of each gripper phase (the subtask's start, and
each step after the executed command flipped), and that estimate is latched for the rest of the
phase: from the start pose the static camera shows where the block is, while later, once the arm
has moved, the estimate drifts towards wherever the arm already is (the demonstrations are always on
target by then). ``GRMGSettings(latch_keypose=False)`` feeds the current estimate instead.

Ablations need no switch here: a no-progress goal generator builds its prompt without the progress
sentence, a no-text policy ignores the instruction, and a policy without a goal input makes the agent
skip goal generation altogether (no diffusion is paid for an input that is never read).

The models are passed in (this module needs neither torch nor the model packages at run time);
:mod:`grmg.agents.factory` loads them from checkpoints.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from grmg.agents.ensemble import TemporalEnsemble
from grmg.images import resize_square
from grmg.sim.cameras import CAMERAS
from grmg.sim.env import Observation, TabletopEnv
from grmg.sim.expert import ExpertAgent
from grmg.sim.runner import run_subtask
from grmg.sim.tasks import Task

if TYPE_CHECKING:  # the models only as types: this module itself never imports torch
    from grmg.goalgen import GoalGenerator
    from grmg.policy import Policy


# Where the goal image comes from. "generated" is GR-MG; the others measure what the goal is worth:
# "oracle" is the frame the scripted expert reaches from the same state (the task done), "copy"
# the current frame itself (no information about the future), "blank" a black image.
GOAL_SOURCES = ("generated", "oracle", "copy", "blank")


@dataclass(frozen=True)
class GRMGSettings:
    regenerate_every: int | None = None  # n; None: N - 1 (the authors' code: every 20 steps with N = 20-22); 0: once
    temporal_ensemble: bool = False
    ensemble_decay: float = 0.01  # ACT's m
    seed: int = 0  # diffusion noise derives from (seed, subtask, generation)
    goal_source: str = "generated"  # GOAL_SOURCES
    latch_keypose: bool = True  # a keypose_input policy: hold each gripper phase's first estimate

    def __post_init__(self) -> None:
        if self.goal_source not in GOAL_SOURCES:
            raise ValueError(f"goal_source must be one of {', '.join(GOAL_SOURCES)}; got {self.goal_source!r}")


def regeneration_interval(settings: GRMGSettings, goal_offset: int) -> int:
    """n, checked against the goal generator's N (its goal offset in control steps); 0 means one goal
    per subtask, never regenerated (a fixed-goal baseline)."""
    n = settings.regenerate_every if settings.regenerate_every is not None else max(1, goal_offset - 1)
    if n == 0:
        return 0
    if n < 0 or (goal_offset > 1 and n >= goal_offset):
        raise ValueError(
            f"regenerate_every must be in 1..N-1 with N = {goal_offset} (the goal generator's goal offset), or 0 "
            f"for one goal per subtask; got {n}: a goal N steps ahead has to be replaced before the robot reaches it"
        )
    return n


def generation_seed(seed: int, subtask: int, generation: int) -> int:
    """Diffusion noise for one goal image, from where it sits in the run rather than from a stream
    consumed across chains: a chain's goals are the same whichever worker process runs it."""
    return int(np.random.SeedSequence([seed, subtask, generation]).generate_state(1)[0])


@dataclass
class AgentState:
    """What the agent is doing, for loggers, viewers and tests (read after each ``act``)."""

    subtask: int = -1  # index of the current subtask since the agent was made
    instruction: str = ""
    step: int = 0  # control steps taken in this subtask
    goal: np.ndarray | None = None  # latest goal image (goal generator resolution); None without goal input
    goal_step: int = -1  # subtask step at which it was generated
    generations: int = 0  # goal images generated in this subtask
    generated_now: bool = False  # whether the last act() generated a new goal
    prompt: str = ""  # the goal generator prompt of the latest goal
    prompt_progress: float = 0.0  # the progress that prompt was built from (floored to its bin there)
    progress: float = 0.0  # the policy's latest predicted progress (0 before the first step)
    chunk: np.ndarray | None = None  # the latest predicted (k, 7) chunk
    action: np.ndarray | None = None  # the action executed at the latest step
    total_generations: int = 0  # over every subtask
    keypose: np.ndarray | None = None  # the latched world-frame keypose of this gripper phase
    phase_gripper: float | None = None  # the gripper command the phase began with
    history: deque = field(default_factory=deque)  # (static, wrist, state); frames as rendered with a backbone
    # the subtask's latest static frames at the goal generator's size, as far back as its past_offset
    recent: deque = field(default_factory=deque)


def oracle_goal(env: TabletopEnv, task: Task, instruction: str, seed: int) -> np.ndarray:
    """The static frame the scripted expert reaches doing ``task`` from the env's current state; the
    state is restored afterwards, so the agent then starts from exactly where the expert did."""
    snapshot = env.get_state()
    run_subtask(env, ExpertAgent(seed), task, instruction)
    frame = env.observe().images["static"]
    env.set_state(snapshot)
    return frame


class GRMGAgent:
    name = "grmg"

    def __init__(self, policy: Policy, goalgen: GoalGenerator | None, settings: GRMGSettings = GRMGSettings()) -> None:
        self.policy, self.goalgen, self.settings = policy, goalgen, settings
        pc = policy.config
        self.uses_goal = bool(pc.use_goal_image)
        if self.uses_goal and goalgen is None:
            raise ValueError("this policy takes a goal image: the agent needs a goal generator")
        self.goal_offset = int(goalgen.config.goal_offset[0]) if goalgen is not None else 0
        self.interval = regeneration_interval(settings, self.goal_offset) if self.uses_goal else 0
        blank = pc.goal_size if pc.backbone else pc.image_size
        self._blank_goal = np.zeros((blank, blank, 3), np.uint8)
        self._ensemble = TemporalEnsemble(pc.chunk, settings.ensemble_decay) if settings.temporal_ensemble else None
        self.past_offset = int(goalgen.config.past_offset) if goalgen is not None else 0
        self.state = AgentState(history=deque(maxlen=pc.history), recent=deque(maxlen=self.past_offset + 1))

    def start_task(self, task: Task | None, instruction: str, env: TabletopEnv | None = None) -> None:
        """A new subtask: empty history, progress 0, a fresh goal at the first step."""
        s = self.state
        self.state = AgentState(
            subtask=s.subtask + 1,
            instruction=instruction,
            total_generations=s.total_generations,
            history=deque(maxlen=self.policy.config.history),
            recent=deque(maxlen=self.past_offset + 1),
        )
        if self._ensemble is not None:
            self._ensemble.reset()
        if self.uses_goal and self.settings.goal_source == "oracle":
            if task is None or env is None:
                raise ValueError("an oracle goal needs the task and the simulator (the expert does the task first)")
            self._oracle = oracle_goal(env, task, instruction, self.settings.seed)

    def act(self, obs: Observation) -> np.ndarray:
        s = self.state
        if s.subtask < 0:
            raise RuntimeError("GRMGAgent.act before start_task")
        if "static" not in obs.images or "wrist" not in obs.images:
            raise ValueError("the GR-MG agent needs rendered observations (EnvConfig(render=True))")
        size = self.policy.config.input_size
        static, wrist = (obs.images[c] if size is None else resize_square(obs.images[c], size) for c in CAMERAS)
        s.history.append((static, wrist, obs.state_vector()))
        if self.past_offset:  # a goal generator that reads the motion: keep its past frame at hand
            s.recent.append(resize_square(obs.images["static"], self.goalgen.config.image_size))
        s.generated_now = self.uses_goal and (s.step % self.interval == 0 if self.interval else s.step == 0)
        if s.generated_now:
            self._generate(obs.images["static"])
        static, wrist, states = (np.stack(x) for x in zip(*s.history, strict=True))
        goal = s.goal if s.goal is not None else self._blank_goal
        new_phase = s.action is None or s.action[6] != s.phase_gripper
        latching = self.policy.config.keypose_input and self.settings.latch_keypose
        latched = s.keypose if latching and not new_phase else None
        command = None if s.action is None else float(s.action[6])  # the command this step continues
        chunk, progress = self.policy.act(static, wrist, states, s.instruction, goal, keypose=latched, command=command)
        if latched is None:
            s.keypose = self.policy.last_keypose
        s.chunk, s.progress = chunk, float(progress)
        s.action = self._ensemble.add(chunk) if self._ensemble is not None else np.asarray(chunk[0], dtype=float)
        if new_phase:
            s.phase_gripper = float(s.action[6])
        s.step += 1
        return s.action

    def _generate(self, static: np.ndarray) -> None:
        s, gen, source = self.state, self.goalgen, self.settings.goal_source
        assert gen is not None
        # the frame the step kept for a motion-reading generator, else the same resize made here
        image = s.recent[-1] if self.past_offset else resize_square(static, gen.config.image_size)
        if source == "generated":
            s.prompt, s.prompt_progress = gen.prompts([s.instruction], [s.progress])[0], s.progress
            seed = generation_seed(self.settings.seed, s.subtask, s.generations)
            past = s.recent[0] if self.past_offset else None  # past_offset steps back, or the subtask's first
            s.goal = gen.generate(image, s.instruction, s.progress, seed=seed, past=past)
        elif source == "oracle":
            s.goal = resize_square(self._oracle, gen.config.image_size)
        elif source == "copy":
            s.goal = image
        else:  # blank
            s.goal = np.zeros_like(image)
        s.goal_step = s.step
        s.generations += 1
        s.total_generations += 1
