"""Run policy: the GR-MG agent drives the live scene, and the operator can take the arm back.

Pick the two checkpoints and an instruction, press **Run policy**: the agent (grmg.agents) becomes
the session's autopilot, acting once per control step on the rendered cameras, so the 3D view shows
it work; the panel shows its latest generated goal image and predicted progress. It stops on the
task's success (when the instruction is one of a task's phrasings), after Max steps, or on **Stop**;
how the run ended stays in the panel (next to the buttons, where the operator looks) until the next.
**Take over** hands control to the gizmo mid-rollout at the arm's current pose and, with "Record the
correction" ticked, starts recording at once, labelled with the instruction: Save in the Record panel
then keeps the correction as a new teleop episode.

The models load on the first Run (torch and the checkpoints: seconds) and stay loaded while the
checkpoint fields keep their paths.
"""

from __future__ import annotations

import numpy as np
import viser

from grmg.episodes.labels import validate_label
from grmg.sim.env import Observation
from grmg.sim.tasks import TASKS, facts_from_world
from workbench.instruction_field import InstructionField
from workbench.labels import match_task, resolve_label
from workbench.markup import plain
from workbench.session import Session, StepEvent
from workbench.ui import Ui


class PolicyPanel:
    def __init__(self, ui: Ui, session: Session, policy: str, goalgen: str) -> None:
        self.session, self.status = session, ui.status
        gui, arbiter = ui.server.gui, ui.arbiter
        self.policy_path = gui.add_text("Policy checkpoint", initial_value=policy, hint="checkpoint or run folder")
        self.goalgen_path = gui.add_text(
            "Goal generator", initial_value=goalgen, hint="empty for a no-goal-image policy"
        )
        self.field = InstructionField(ui, hint="What the agent is told")
        self.max_steps = gui.add_number("Max steps", 150, min=1, step=1)
        self.record_correction = gui.add_checkbox("Record the correction", initial_value=True,
                                                  hint="Take over also starts recording")  # fmt: skip
        for handle in (self.policy_path, self.goalgen_path, self.max_steps, self.record_correction):
            arbiter.input(handle)
        self.run = gui.add_button("Run policy", icon=viser.Icon.PLAYER_PLAY)
        self.stop = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP, disabled=True)
        self.take_over = gui.add_button("Take over", icon=viser.Icon.HAND_GRAB, disabled=True)
        self.run.on_click(arbiter.command(lambda _: self.start()))
        self.stop.on_click(arbiter.command(lambda _: self.finish("stopped")))
        self.take_over.on_click(arbiter.command(lambda _: self.hand_over()))
        size = session.config.image_size
        self.goal = gui.add_image(np.zeros((size, size, 3), np.uint8), label="goal image", format="jpeg")
        self.progress = gui.add_progress_bar(0.0)
        self.info = gui.add_markdown("Not running.")
        self.agent = None
        self._factory = None
        self._task = None
        self._start_world = None
        session.step_listeners.append(self._stepped)

    # ------------------------------------------------------------------ operator commands
    def _load(self):
        from grmg.agents.factory import GRMGAgentFactory

        policy, goalgen = self.policy_path.value.strip(), self.goalgen_path.value.strip() or None
        if not policy:
            raise ValueError("give a policy checkpoint (or run folder)")
        f = self._factory
        if f is None or (str(f.policy), f.goalgen and str(f.goalgen)) != (policy, goalgen):
            self.status.say("Loading the policy and goal generator...")
            f = GRMGAgentFactory(policy, goalgen)
            f.models()  # a bad path or checkpoint raises here, reported to the tab
            self._factory = f
        return f

    def start(self) -> None:
        instruction = validate_label(self.field.text.value)
        agent = self._load()(self.session.seed)
        task = match_task(instruction)
        with self.session.lock:
            self._task = TASKS[task] if task else None
            self._start_world = self.session.env.world_state()
            if self._task is not None and not self._task.precondition(facts_from_world(self._start_world)):
                raise ValueError(f"{task} is not feasible in this scene (is it done already?): Reset or change it")
            agent.start_task(self._task, instruction, self.session.env)
            self.session.set_driver(self._act)
            self.agent = agent
        self._show_running(True)
        until = f"until {task} succeeds or " if task else "for "
        self.status.say(f"The policy drives: {instruction!r}, {until}{int(self.max_steps.value)} steps.")

    def finish(self, why: str) -> None:
        """Stop the agent; the gizmo takes over where the arm is (the Teleop panel is told by the session)."""
        with self.session.lock:
            if self.agent is None:
                return
            steps = self.agent.state.step
            self.session.clear_driver()
            self.agent = None
        self._show_running(False)
        self.info.content = f"**Last run:** {plain(why)} after {steps} steps."  # why may quote a model error
        self.status.say(f"Policy {why} after {steps} steps.")

    def hand_over(self) -> None:
        instruction = self.agent.state.instruction if self.agent is not None else ""
        self.finish("handed over")
        if self.record_correction.value:
            self.session.start_recording(resolve_label(instruction, no_text=False))  # the Record panel shows it
            self.status.say("You have the arm and the correction is recording: drag the gizmo, then Save or Discard.")

    # ------------------------------------------------------------------ the control step
    def _act(self, obs: Observation) -> np.ndarray:
        """The autopilot (inside Session.step). A failing model stops the agent, not the control loop:
        the arm holds still for this step and the gizmo takes over."""
        try:
            return self.agent.act(obs)  # type: ignore[union-attr]
        except Exception as e:  # any model error; the live scene must go on
            self.finish(f"failed ({type(e).__name__}: {e})")
            return np.array([0, 0, 0, 0, 0, 0, self.session.gripper], dtype=float)

    def _stepped(self, event: StepEvent) -> None:
        agent = self.agent
        if agent is None:
            return
        s = agent.state
        if s.generated_now and s.goal is not None:
            self.goal.image = s.goal
        self.progress.value = 100 * float(np.clip(s.progress, 0, 1))
        self.info.content = f"step {s.step} · goal images {s.generations} · progress {s.progress:.2f}"
        if self._task is not None and self._task.success(self._start_world, self.session.env.world_state()):
            self.finish(f"succeeded ({self._task.name})")
        elif s.step >= int(self.max_steps.value):
            self.finish("reached Max steps")

    def _show_running(self, on: bool) -> None:
        self.run.disabled = on
        self.stop.disabled = self.take_over.disabled = not on
