"""Hindsight labelling and deleting: Relabel / Clear label / Delete the selected episode, and Restore
from the trash. Delete moves the file to ``<folder>/trash/`` (``grmg.episodes.folder.trash``), so
nothing is lost; relabels rewrite the file atomically (``relabel``)."""

from __future__ import annotations

import viser

from grmg.episodes.folder import EpisodeEntry, list_trash, relabel, restore, trash
from workbench.browser import EpisodeBrowser
from workbench.ui import Ui

NOTHING = "(trash is empty)"


class CurationPanel:
    def __init__(self, ui: Ui, browser: EpisodeBrowser) -> None:
        self.folder = ui.folder
        self.browser = browser
        self.status = ui.status
        gui, arbiter = ui.server.gui, ui.arbiter
        self.new_label = gui.add_text("New label", initial_value="", hint="Instruction for the selected episode")
        self.relabel = gui.add_button("Relabel", icon=viser.Icon.TAG)
        self.clear = gui.add_button("Clear label", icon=viser.Icon.TAG_OFF)
        self.delete = gui.add_button("Delete (to trash)", color="red", icon=viser.Icon.TRASH)
        self.trashed = gui.add_dropdown("Trash", (NOTHING,), initial_value=NOTHING)
        self.restore = gui.add_button("Restore", icon=viser.Icon.RESTORE)
        arbiter.input(self.new_label)
        arbiter.input(self.trashed)
        self.relabel.on_click(arbiter.command(lambda _: self.set_label(self.new_label.value)))
        self.clear.on_click(arbiter.command(lambda _: self.set_label(None)))
        self.delete.on_click(arbiter.command(lambda _: self.trash_selected()))
        self.restore.on_click(arbiter.command(lambda _: self.restore_chosen()))
        browser.selection_listeners.append(self._selected)

    def _require_selection(self) -> EpisodeEntry:
        if self.browser.selected is None:
            raise ValueError("select an episode in the browser first")
        return self.browser.selected

    def _selected(self, entry: EpisodeEntry | None) -> None:
        self.new_label.value = entry.meta.instruction if entry and entry.meta else ""

    def set_label(self, text: str | None) -> None:
        """Relabel the selected episode (None clears its text: ``full`` becomes ``no_text``)."""
        entry = self._require_selection()
        meta = relabel(self.folder, entry.id, text)
        self.browser.refresh(select=entry.id)
        self.status.say(
            f"Relabelled {entry.id}: '{meta.instruction}' ({meta.annotation})."
            if meta.instruction
            else f"Cleared the label of {entry.id} (now {meta.annotation})."
        )

    def trash_selected(self) -> None:
        entry = self._require_selection()
        self.browser.select(None)
        moved = trash(self.folder, entry.id)
        self.browser.refresh()
        self.refresh_trash()
        self.status.say(f"Moved {entry.id} to {moved.parent} (Restore brings it back).")

    def restore_chosen(self) -> None:
        episode_id = self.trashed.value
        if episode_id == NOTHING:
            raise ValueError("the trash is empty")
        restore(self.folder, episode_id)
        self.browser.refresh()
        self.refresh_trash()
        self.status.say(f"Restored {episode_id}.")

    def refresh_trash(self) -> None:
        ids = tuple(e.id for e in reversed(list_trash(self.folder)))
        self.trashed.options = ids or (NOTHING,)
        self.trashed.value = ids[0] if ids else NOTHING
