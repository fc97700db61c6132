"""What a text label may be: the one rule for every way an instruction enters an episode (recording
in the workbench, ``grmg data generate``, ``import-video``, hindsight relabelling), enforced by
``EpisodeMeta.validate`` so that no writer can store a label the relabel command would refuse."""

from __future__ import annotations

import unicodedata

MAX_LABEL_CHARS = 500
_LINE_BREAKS = ("Zl", "Zp")  # U+2028, U+2029: not control characters, but they break a label into lines


def validate_label(text: object) -> str:
    """The label as stored: trimmed, 1-500 characters of valid UTF-8 without control characters or
    line breaks. ValueError naming the problem and the value otherwise."""
    if not isinstance(text, str):
        raise ValueError(f"label must be a string; got {type(text).__name__} {text!r}")
    label = text.strip()
    try:
        label.encode("utf-8")
    except UnicodeEncodeError as e:
        raise ValueError(f"label is not valid UTF-8 ({e.reason} at character {e.start}); got {text!r}") from None
    if not label:
        raise ValueError(f"label must not be empty or only whitespace; got {text!r}")
    if len(label) > MAX_LABEL_CHARS:
        raise ValueError(f"label must be at most {MAX_LABEL_CHARS} characters; got {len(label)}: {label[:40]!r}...")
    for i, ch in enumerate(label):
        category = unicodedata.category(ch)
        if category == "Cc" or category in _LINE_BREAKS:
            raise ValueError(f"label must not contain control characters; got {ch!r} at position {i} in {text!r}")
    return label
