"""Seeding from (seed, epoch, index): each epoch draws new random variations, and a run is reproducible
whatever the number of workers (docs/decisions.md fixes the reference's per-index, partly unseeded draws)."""

from __future__ import annotations

import numpy as np

# Streams keep the draws for different purposes independent for the same (seed, epoch, index).
STREAM_HOMOGRAPHY = 1
STREAM_PHOTOMETRIC = 2
STREAM_PARTNER = 3
STREAM_SAMPLER = 4


def rng_for(seed: int, epoch: int, index: int, stream: int) -> np.random.Generator:
    """An independent numpy generator for one (seed, epoch, index, stream)."""
    return np.random.default_rng([int(seed), int(epoch), int(index), int(stream)])


def truncated_normal(rng: np.random.Generator, mean: float, std: float, size: int | None = None,
                     bound: float = 2.0) -> np.ndarray:
    """Normal draws truncated to mean +- bound * std, by rejection."""
    n = 1 if size is None else size
    if std <= 0:
        out = np.full(n, mean, dtype=np.float64)
    else:
        out = np.empty(0)
        while out.size < n:
            draw = rng.normal(0.0, 1.0, size=2 * n + 4)
            out = np.concatenate([out, draw[np.abs(draw) <= bound]])
        out = mean + std * out[:n]
    return out if size is not None else out[:1].reshape(())
