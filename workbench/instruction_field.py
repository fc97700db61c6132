"""An instruction text field with a suggestions dropdown (every task phrasing), guarded by the arbiter:
picking a suggestion fills the field and the dropdown goes back to its prompt. Used by the Record
panel (the episode's label) and the Run policy panel (what the agent is told)."""

from __future__ import annotations

from workbench.labels import suggestions
from workbench.ui import Ui

PICK = "(pick a suggestion)"


class InstructionField:
    def __init__(self, ui: Ui, hint: str) -> None:
        gui = ui.server.gui
        self.text = gui.add_text("Instruction", initial_value="", hint=hint)
        self.suggest = gui.add_dropdown("Suggestions", (PICK, *suggestions()), initial_value=PICK)
        ui.arbiter.input(self.text)
        ui.arbiter.input(self.suggest, self._suggested)

    def _suggested(self, choice: str) -> None:
        if choice != PICK:
            self.text.value = choice
            self.suggest.value = PICK
