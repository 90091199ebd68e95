"""Batch samplers: the half-and-half training mix (docs/decisions.md) and a sharded evaluation order.

Both yield ``(index, epoch)`` keys so that datasets seed their random warps by epoch even inside persistent
worker processes, and both split the work across distributed ranks themselves (disjoint samples per rank).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
from torch.utils.data import Sampler

from .randomness import STREAM_SAMPLER, rng_for


class MixedBatchSampler(Sampler[list[tuple[int, int]]]):
    """Batches drawing a fixed share from each source, capped at ``frames_per_epoch`` frames per epoch.

    Args:
        source_sizes: number of samples of each source, in the order of a ConcatDataset over them.
        fractions: share of each source in a batch (normalised); one source = all from it.
        batch_size: samples per batch (per rank).
        frames_per_epoch: frames per epoch over all ranks (the paper: 10,000).
        seed: the draw of epoch e depends on (seed, e) only.
        rank, world_size: this process's share; ranks see disjoint samples while each source's epoch
            draw has no repeats (a source smaller than its share of the epoch is cycled).
    """

    def __init__(self, source_sizes: Sequence[int], fractions: Sequence[float], batch_size: int,
                 frames_per_epoch: int = 10_000, seed: int = 42, rank: int = 0, world_size: int = 1) -> None:
        if len(source_sizes) != len(fractions) or not source_sizes:
            raise ValueError("one fraction per source is needed")
        if any(n <= 0 for n in source_sizes):
            raise ValueError(f"every source needs samples, got sizes {list(source_sizes)}")
        if batch_size < len(source_sizes) and len(source_sizes) > 1:
            raise ValueError(f"batch_size {batch_size} cannot hold a sample of each of {len(source_sizes)} sources")
        self.sizes = list(source_sizes)
        self.offsets = np.cumsum([0, *self.sizes[:-1]])
        self.counts = self._split(batch_size, fractions)
        self.batch_size, self.seed = batch_size, seed
        self.rank, self.world_size = rank, world_size
        self.batches_per_rank = max(1, frames_per_epoch // (batch_size * world_size))
        self.epoch = 0

    @staticmethod
    def _split(batch_size: int, fractions: Sequence[float]) -> list[int]:
        share = np.asarray(fractions, dtype=np.float64)
        if (share < 0).any() or share.sum() <= 0:
            raise ValueError(f"fractions must be >= 0 and not all 0, got {list(fractions)}")
        counts = np.floor(share / share.sum() * batch_size).astype(int)
        counts[np.argmax(share)] += batch_size - counts.sum()
        return counts.tolist()

    def set_epoch(self, epoch: int) -> None:
        """Called by Lightning at the start of every epoch."""
        self.epoch = epoch

    def __len__(self) -> int:
        return self.batches_per_rank

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        rng = rng_for(self.seed, self.epoch, 0, STREAM_SAMPLER)
        total_batches = self.batches_per_rank * self.world_size
        streams = []
        for size, count, offset in zip(self.sizes, self.counts, self.offsets):
            needed = total_batches * count
            order = np.concatenate([rng.permutation(size) for _ in range(-(-needed // size))])[:needed]
            streams.append(order.reshape(total_batches, count) + offset)
        for b in range(self.rank, total_batches, self.world_size):
            yield [(int(i), self.epoch) for s in streams for i in s[b]]


class ShardedBatchSampler(Sampler[list[tuple[int, int]]]):
    """Fixed indices in order, split across ranks (rank r takes every world_size-th), batched; epoch 0 always,
    so that validation sees the same warps at every check."""

    def __init__(self, indices: Sequence[int], batch_size: int, rank: int = 0, world_size: int = 1) -> None:
        self.indices = list(indices)[rank::world_size]
        self.batch_size = batch_size

    def __len__(self) -> int:
        return -(-len(self.indices) // self.batch_size)

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        for start in range(0, len(self.indices), self.batch_size):
            yield [(i, 0) for i in self.indices[start : start + self.batch_size]]


def evenly_spaced(n: int, limit: int | None) -> list[int]:
    """``limit`` indices spread evenly over range(n) (all of them when limit is None or >= n)."""
    if limit is None or limit >= n:
        return list(range(n))
    return np.unique(np.linspace(0, n - 1, max(limit, 1)).round().astype(int)).tolist()
