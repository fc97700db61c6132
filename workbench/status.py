"""The shared status line: the last thing that happened, as every tab sees it."""

from __future__ import annotations

import time

import viser

from workbench.markup import plain


class StatusLine:
    def __init__(self, server: viser.ViserServer) -> None:
        self.handle = server.gui.add_markdown("Ready.")
        self.text = "Ready."

    def say(self, text: str) -> None:
        """Show ``text`` literally (it often quotes an instruction or a file name: see ``markup``)."""
        self.text = text
        self.handle.content = f"`{time.strftime('%H:%M:%S')}` {plain(text)}"
