"""Deterministic data order: which sample every rank sees at every step is a function of (seed, step).

The run reads an endless stream of *positions* 0, 1, 2, ...; position p belongs to epoch p // n and
names sample perm_e[p % n], where perm_e is a permutation drawn from (seed, epoch). Step s uses the
global positions [s*B, (s+1)*B) and rank r of W takes the contiguous slice of B/W of them. Resuming
at step s therefore only needs s (no iterator state), and the union of the ranks' batches is the
batch a single process would draw, so the world size does not change what is learned.

Random choices inside a dataset's `__getitem__` (augmentation, which future frame to use) are made
reproducible the same way: `PositionDataset` seeds Python's, NumPy's and torch's global generators
from (seed, position) around each item and restores them afterwards, so the item is the same in a
worker process, in the main process, before and after a resume.
"""

from __future__ import annotations

import contextlib
import random
from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

_DATA_STREAM = 0x5EED  # keeps the data seeds apart from the per-step training seeds


def derive_seed(*parts: int) -> int:
    """A 63-bit seed from integers, well mixed (NumPy's SeedSequence)."""
    return int(np.random.SeedSequence([p & 0xFFFFFFFFFFFFFFFF for p in parts]).generate_state(2, np.uint64)[0] >> 1)


class DataOrder:
    """The endless, seeded stream of dataset indices."""

    def __init__(self, size: int, seed: int):
        if size < 1:
            raise ValueError("the training dataset is empty")
        self.size = size
        self.seed = seed
        self._epoch = -1
        self._perm = np.empty(0, dtype=np.int64)

    def index(self, position: int) -> int:
        epoch, offset = divmod(position, self.size)
        if epoch != self._epoch:
            rng = np.random.default_rng([_DATA_STREAM, self.seed, epoch])
            self._perm, self._epoch = rng.permutation(self.size), epoch
        return int(self._perm[offset])


class StepBatchSampler(Sampler[list[int]]):
    """Yields, for steps start..total-1, the stream positions of this rank's share of each global batch."""

    def __init__(self, batch_size: int, start_step: int, total_steps: int, rank: int = 0, world_size: int = 1):
        if batch_size % world_size:
            raise ValueError(f"batch_size {batch_size} is not divisible by the {world_size} training processes")
        self.local = batch_size // world_size
        self.batch_size = batch_size
        self.start_step, self.total_steps = start_step, total_steps
        self.rank = rank

    def __len__(self) -> int:
        return max(0, self.total_steps - self.start_step)

    def __iter__(self) -> Iterator[list[int]]:
        for step in range(self.start_step, self.total_steps):
            first = step * self.batch_size + self.rank * self.local
            yield list(range(first, first + self.local))


@contextlib.contextmanager
def seeded_global_rngs(seed: int) -> Iterator[None]:
    """Seed the global CPU generators for a block, then put their previous states back."""
    py_state, np_state, torch_state = random.getstate(), np.random.get_state(), torch.random.get_rng_state()
    random.seed(seed)
    np.random.seed(seed & 0xFFFFFFFF)
    torch.random.default_generator.manual_seed(seed)
    try:
        yield
    finally:
        random.setstate(py_state)
        np.random.set_state(np_state)
        torch.random.set_rng_state(torch_state)


class PositionDataset(Dataset):
    """Maps a stream position to its sample, with the item's randomness seeded from (seed, position)."""

    def __init__(self, dataset: Dataset, seed: int):
        self.dataset = dataset
        self.seed = seed
        self.order = DataOrder(len(dataset), seed)

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, position: int):
        with seeded_global_rngs(derive_seed(_DATA_STREAM, self.seed, position)):
            return self.dataset[self.order.index(position)]
