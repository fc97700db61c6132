"""Text from files and tabs shown inside viser markdown, literally.

viser renders the raw HTML inside markdown without sanitising it (scripts included), and episode
instructions, file names, upload names and error messages come from outside: an instruction like
``<img src=x onerror=...>`` would run in every tab. ``plain`` escapes the characters HTML and the
table syntax act on; ``nowrap`` keeps a cell on one line (an id breaks at its hyphen otherwise).
"""

from __future__ import annotations

import html


def plain(text: str) -> str:
    """``text`` as literal markdown: ``&``, ``<``, ``>`` as entities, ``|`` and ``\\`` backslash-escaped
    (so a table cell stays one cell)."""
    return html.escape(text.replace("\\", "\\\\").replace("|", "\\|"), quote=False)


def nowrap(text: str) -> str:
    """``text`` (escaped) that the browser never breaks across lines."""
    return f'<span style="white-space: nowrap">{plain(text)}</span>'
