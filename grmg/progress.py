"""Task progress as GR-MG uses it: a bin of ten per cent, and the sentence appended to the prompt.

Shared by the goal-generation dataset (targets), the goal generator (prompt construction) and the
closed-loop agent (which feeds the policy's predicted progress back into the prompt), so the three
can never disagree on the formula (docs/architecture.md, "Goal generator").
"""

from __future__ import annotations

import math

N_BINS = 10


def progress_bin(frame: int, length: int) -> int:
    """Bin of frame ``frame`` (0-based) in an episode of ``length`` frames: min(9, int((frame+1)/length*10))."""
    if length < 1 or not 0 <= frame < length:
        raise ValueError(f"frame must be in [0, length) with length >= 1; got frame={frame}, length={length}")
    return min(N_BINS - 1, int((frame + 1) / length * N_BINS))


def bin_of_progress(progress: float) -> int:
    """Floor a predicted progress in [0, 1] to its bin (values outside are clamped; NaN is an error)."""
    if not math.isfinite(progress):
        raise ValueError(f"progress must be finite; got {progress!r}")
    return min(N_BINS - 1, max(0, int(progress * N_BINS)))


def progress_sentence(bin_: int) -> str:
    if not 0 <= bin_ < N_BINS:
        raise ValueError(f"progress bin must be in 0..{N_BINS - 1}; got {bin_}")
    return f"And {bin_ * 10}% of the instruction has been completed."


def progress_prompt(instruction: str, bin_: int | None) -> str:
    """The goal generator's prompt: the instruction, then the progress sentence (None: the ablation
    without progress, the bare instruction)."""
    text = instruction.strip()
    if bin_ is None:
        return text
    return f"{text} {progress_sentence(bin_)}" if text else progress_sentence(bin_)
