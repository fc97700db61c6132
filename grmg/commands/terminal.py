"""Text from files, made safe to print in a terminal table.

File names and metadata strings come from whoever made the files: an escape sequence in a name
would reach the terminal (recolour it, move the cursor, retitle the window) and a tab or a newline
would break the columns of a listing. ``printable`` escapes them the way ``repr`` does, so what is
printed is one line that shows exactly which characters are there.
"""

from __future__ import annotations

import unicodedata


def _escape(char: str) -> str:
    if char == "\\":
        return "\\\\"  # so that an escaped tab and a literal backslash-t never look the same
    if unicodedata.category(char)[0] == "C":  # control, format (bidi overrides), unassigned, private, surrogate
        return repr(char)[1:-1]
    return char


def printable(text: str) -> str:
    """``text`` with backslashes and every control, format or unassigned character escaped as by
    ``repr`` (``\\t``, ``\\n``, ``\\x1b``, ``\\u202e``); everything else, accents and symbols
    included, is kept as it is."""
    return "".join(map(_escape, text))
