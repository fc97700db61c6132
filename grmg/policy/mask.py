"""Token order and the trunk's attention mask (docs/architecture.md, "Policy").

The sequence is ``[goal tokens] + step 0 + step 1 + ... + step T-1`` and every step holds the same
slots in the same order::

    text, state, static x R, wrist x R, [ACT], [OBS] x n_obs, [PROG]

Rules, with True meaning "row may attend to column":

- goal tokens see each other only: they are a fixed summary of the goal that every later token reads;
- an input token (text, state, images) of step t sees the goal and every input token of steps <= t,
  its own step included in both directions (the inputs of one step are one observation);
- a query token of step t sees exactly what the inputs of step t see;
- no token, not even the query itself, attends to a query token, so the queries are pure read-outs
  and adding or removing them never changes any other token's value.

Because the order is step-major, the mask for T steps is the top-left block of the mask for h
steps, which is why a forward with a shorter history equals the prefix of a full one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import torch

GOAL_STEP = -1  # the goal's "step": before every real step


@dataclass(frozen=True)
class TokenLayout:
    goal_tokens: int  # 0 when the goal image is ablated
    image_tokens: int  # R per camera
    obs_tokens: int

    @cached_property
    def slots(self) -> tuple[str, ...]:
        r = self.image_tokens
        return ("text", "state", *["static"] * r, *["wrist"] * r, "act", *["obs"] * self.obs_tokens, "prog")

    @property
    def per_step(self) -> int:
        return len(self.slots)

    def index(self, name: str) -> slice:
        """Where the slots called ``name`` sit within a step (they are contiguous)."""
        hits = [i for i, s in enumerate(self.slots) if s == name]
        return slice(hits[0], hits[-1] + 1)

    @cached_property
    def query_slots(self) -> torch.Tensor:
        return torch.tensor([s in ("act", "obs", "prog") for s in self.slots])

    def length(self, steps: int) -> int:
        return self.goal_tokens + steps * self.per_step

    def token_steps(self, steps: int) -> torch.Tensor:
        """(L,) the step of every token, GOAL_STEP for the goal tokens."""
        per_step = torch.arange(steps).repeat_interleave(self.per_step)
        return torch.cat([torch.full((self.goal_tokens,), GOAL_STEP), per_step])

    def token_is_query(self, steps: int) -> torch.Tensor:
        return torch.cat([torch.zeros(self.goal_tokens, dtype=torch.bool), self.query_slots.repeat(steps)])

    def attention_mask(self, steps: int) -> torch.Tensor:
        """(L, L) bool: row i may attend to column j iff j is not a query and step(j) <= step(i)."""
        step = self.token_steps(steps)
        return ~self.token_is_query(steps)[None, :] & (step[None, :] <= step[:, None])
