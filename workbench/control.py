"""Which browser tab drives: any number watch, one holds control (a *Take control* button).

The GUI is shared (viser synchronises every server-side element across tabs, and a tab that opens
later is sent the current state), so a watcher's click or keystroke reaches the server like the
holder's. Every workbench callback therefore goes through :meth:`ControlArbiter.command` or
:meth:`ControlArbiter.input`: a watcher's button press is refused with a notification, and a
watcher's edit of a shared field is put back to the last accepted value, for every tab. The first
tab to connect gets control, so a single user never has to ask for it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import viser

from grmg.episodes import EpisodeError


class ControlArbiter:
    def __init__(self, server: viser.ViserServer, folder: viser.GuiFolderHandle) -> None:
        self.server = server
        self.folder = folder
        self.holder: int | None = None
        self.holder_left: list[Callable[[int], None]] = []  # called with the id of a holder whose tab closed
        self._lock = threading.RLock()
        # viser runs callbacks on a thread pool; operator actions run one at a time (re-entrant: an
        # action that sets a guarded field triggers that field's callback on the same thread).
        self._actions = threading.RLock()
        self._panels: dict[int, tuple[viser.GuiMarkdownHandle, viser.GuiButtonHandle]] = {}
        self._closed = False
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    # ------------------------------------------------------------------ tabs
    def _connect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            if self._closed:
                return
            with self.folder:
                text = client.gui.add_markdown("")
                button = client.gui.add_button("Take control", icon=viser.Icon.HAND_GRAB)
            button.on_click(lambda _: self.take(client.client_id))
            self._panels[client.client_id] = (text, button)
            if self.holder is None:
                self.holder = client.client_id
            self._refresh()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._panels.pop(client.client_id, None)
            if self._closed or self.holder != client.client_id:
                return
            self.holder = None
            self._refresh()
        for callback in self.holder_left:
            callback(client.client_id)

    def close(self) -> None:
        """Before the server stops: the tabs' panels are about to be removed with their connections,
        so the disconnects that follow must neither update them nor run the holder-left callbacks
        (the workbench is already finishing what they would)."""
        with self._lock:
            self._closed = True
            self._panels.clear()

    def take(self, client_id: int) -> None:
        with self._lock:
            previous = self.holder
            self.holder = client_id
            self._refresh()
        clients = self.server.get_clients()
        if previous is not None and previous != client_id and previous in clients:
            clients[previous].add_notification(
                "Control taken", f"Tab {client_id} took control; you are watching now.", auto_close_seconds=5
            )

    def _refresh(self) -> None:
        for cid, (text, button) in self._panels.items():
            # A tab that left at the same moment may have had its panel removed by viser before its own
            # disconnect reaches us; viser refuses writes to removed handles (its only removal flag).
            if text._impl.removed or button._impl.removed:
                continue
            if cid == self.holder:
                text.content = f"**You have control** (tab {cid})."
            elif self.holder is None:
                text.content = f"Nobody has control (you are tab {cid})."
            else:
                text.content = f"Watching: tab {self.holder} has control (you are tab {cid})."
            button.disabled = cid == self.holder

    # ------------------------------------------------------------------ guarding callbacks
    def allows(self, event: viser.GuiEvent | viser.TransformControlsEvent) -> bool:
        """The holder and the server itself (``client_id`` None: a programmatic change) may act."""
        return event.client_id is None or event.client_id == self.holder

    def command(self, action: Callable[[viser.GuiEvent], None]) -> Callable[[viser.GuiEvent], None]:
        """A button callback that only the holder may trigger; an operator error (a refused action,
        a bad label, a broken file) becomes a notification for the tab that clicked."""

        def run(event: viser.GuiEvent) -> None:
            if not self.allows(event):
                notify(event, "You are watching", "Press Take control first.")
                return
            try:
                with self._actions:
                    action(event)
            except (RuntimeError, ValueError, OSError, EpisodeError) as e:
                notify(event, "Not done", str(e))

        return run

    def input(self, handle: viser.GuiInputHandle[Any], apply: Callable[[Any], None] | None = None) -> None:
        """Guard a shared input: the holder's changes are applied (``apply`` may refuse by raising),
        anyone else's are put back."""
        accepted = [handle.value]

        def on_update(event: viser.GuiEvent) -> None:
            value = handle.value
            if value == accepted[0]:
                return
            if not self.allows(event):
                handle.value = accepted[0]
                notify(event, "You are watching", "Press Take control first.")
                return
            try:
                if apply is not None:
                    with self._actions:
                        apply(value)
                accepted[0] = value
            except (RuntimeError, ValueError) as e:
                handle.value = accepted[0]
                notify(event, "Not done", str(e))

        handle.on_update(on_update)


def notify(event: viser.GuiEvent | viser.TransformControlsEvent, title: str, body: str) -> None:
    """A short notification for the tab behind an event (nothing for programmatic changes)."""
    if event.client is not None:
        event.client.add_notification(title, body, auto_close_seconds=6)
