"""Record / Save / Discard, the elapsed-time and frame counter, and the label fields.

The instruction field takes free text; the suggestions dropdown fills it with one of the task
registry's phrasings; "No text label" overrides both. All three outcomes are normal (see
:mod:`workbench.labels`). The label is read when Save is pressed. A recording started elsewhere (the
Run policy panel's Take over, through the session) shows here the same way, with its instruction.
"""

from __future__ import annotations

from collections.abc import Callable

import viser

from grmg.episodes.labels import validate_label
from workbench.instruction_field import InstructionField
from workbench.labels import Label, resolve_label
from workbench.recording import SavedEpisode
from workbench.session import Session
from workbench.ui import Ui


def describe(saved: SavedEpisode) -> str:
    meta = saved.meta
    text = f"'{meta.instruction}'" if meta.instruction else "no text label"
    outcome = "" if meta.success is None else (", success" if meta.success else ", task not achieved")
    flag = " (interrupted: the controlling tab closed)" if meta.interrupted else ""
    return f"Saved {meta.id}: {saved.frames} frames, {text}{f', task {meta.task}' if meta.task else ''}{outcome}{flag}."


class RecordPanel:
    def __init__(self, ui: Ui, session: Session) -> None:
        self.session = session
        self.status = ui.status
        self.saved_listeners: list[Callable[[SavedEpisode], None]] = []
        gui, arbiter = ui.server.gui, ui.arbiter
        self.record = gui.add_button("Record", color="red", icon=viser.Icon.PLAYER_RECORD)
        self.save = gui.add_button("Save", color="green", icon=viser.Icon.DEVICE_FLOPPY, disabled=True)
        self.discard = gui.add_button("Discard", icon=viser.Icon.TRASH, disabled=True)
        self.counter = gui.add_markdown("Not recording.")
        field = InstructionField(ui, hint="What the episode shows; may stay empty")
        self.instruction, self.suggest = field.text, field.suggest
        self.no_text = gui.add_checkbox("No text label", initial_value=False, hint="Save as a no_text episode")
        arbiter.input(self.no_text)
        self.record.on_click(arbiter.command(lambda _: self.start()))
        self.save.on_click(arbiter.command(lambda _: self.finish(interrupted=False)))
        self.discard.on_click(arbiter.command(lambda _: self.drop()))
        session.recording_listeners.append(self._started)

    def label(self) -> Label:
        no_text = self.no_text.value
        text = "" if no_text or not self.instruction.value.strip() else validate_label(self.instruction.value)
        return resolve_label(text, no_text)

    def start(self) -> None:
        self.session.start_recording(self.label())

    def _started(self, episode: str, label: Label) -> None:
        """A recording began (Record here, or Take over): show it, with its instruction in the field."""
        if label.instruction and label.instruction != " ".join(self.instruction.value.split()):
            self.instruction.value = label.instruction
        self._show_recording(True)
        self.status.say(f"Recording {episode} (variant {self.session.variant}, seed {self.session.seed}).")

    def finish(self, interrupted: bool) -> None:
        """Save the running recording; an invalid label raises before anything is closed."""
        self._report(self.session.save_recording(self.label(), interrupted=interrupted))

    def finish_interrupted(self) -> None:
        """Save a running recording as interrupted; nothing to do when none runs.

        Two threads can get here at once (the controlling tab closes while the workbench stops), so
        the check and the save happen under the session's lock and exactly one of them saves it.
        """
        with self.session.lock:
            if not self.session.recorder.active:
                return
            saved = self.session.save_recording(self.label(), interrupted=True)
        self._report(saved)

    def _report(self, saved: SavedEpisode | None) -> None:
        self._show_recording(False)
        if saved is None:
            self.status.say("Nothing recorded yet (no control step ran): nothing saved.")
            return
        self.status.say(describe(saved))
        for listener in self.saved_listeners:
            listener(saved)

    def drop(self) -> None:
        self.session.discard_recording()
        self._show_recording(False)
        self.status.say("Recording discarded.")

    def tick(self) -> None:
        """Refresh the counter (called after every control step while recording)."""
        recorder = self.session.recorder
        if recorder.active:
            self.counter.content = f"**● REC** {recorder.elapsed_s:5.1f} s · {recorder.frames} frames"

    def _show_recording(self, on: bool) -> None:
        self.record.disabled = on
        self.save.disabled = self.discard.disabled = not on
        self.counter.content = "**● REC** 0.0 s · 0 frames" if on else "Not recording."
