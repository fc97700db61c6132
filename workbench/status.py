"""The shared status line: the last thing that happened, as every tab sees it."""

from __future__ import annotations

import time

import viser


class StatusLine:
    def __init__(self, server: viser.ViserServer) -> None:
        self.handle = server.gui.add_markdown("Ready.")
        self.text = "Ready."

    def say(self, text: str) -> None:
        self.text = text
        self.handle.content = f"`{time.strftime('%H:%M:%S')}` {text}"
