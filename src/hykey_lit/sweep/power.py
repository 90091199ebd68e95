"""Power before runs (``python -m hykey_lit.sweep plan FILE --detect 3 --metric mAA@10``): from a finished pilot
study's per-pair test values, the variance components of a comparison between two cells, and the replicates (and
test pairs) it needs to detect a given difference.

The model of one per-pair value of cell c, seed s, pair p: y = mu_c + seed_(c,s) + pair_p + (cell x pair)_(c,p) +
e_(c,s,p). Both cells are tested on the same pairs, so pair_p cancels in their difference D (the mean over seeds
and pairs of one minus the other's), and with S seeds each and P pairs

    Var(D) = 2 s_seed^2 / S + 2 s_cp^2 / P + 2 s_e^2 / (S P).

The components come from method-of-moments (ANOVA) estimates on the pilot, clipped at zero: s_e^2 from each cell's
seed x pair residual mean square, s_seed^2 from the spread of each cell's seed means (less s_e^2 / P), s_cp^2 from
the spread over pairs of the difference of the two cells' pair means (less the seeds' share). A difference delta
is detected with power 1 - beta at level alpha (two-sided, normal approximation) when
(z_(1 - alpha/2) + z_(1 - beta)) * sqrt(Var(D)) <= delta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm


@dataclass(frozen=True)
class Components:
    """Variance components of a two-cell comparison (in the metric's unit squared) and the pilot's design."""

    seed: float
    pair_cell: float
    residual: float
    seeds: tuple[int, int]
    pairs: int
    difference: float  # the pilot's estimate of D

    def standard_error(self, seeds: int, pairs: int | None = None) -> float:
        p = self.pairs if pairs is None else pairs
        return math.sqrt(2 * self.seed / seeds + 2 * self.pair_cell / p + 2 * self.residual / (seeds * p))


def _residual_ms(y: np.ndarray) -> tuple[float, int]:
    s, p = y.shape
    if s < 2 or p < 2:
        return 0.0, 0
    r = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()
    dof = (s - 1) * (p - 1)
    return float((r**2).sum() / dof), dof


def variance_components(a: np.ndarray, b: np.ndarray) -> Components:
    """Components from two (seeds, pairs) arrays of per-pair values on the same pairs (``sweep/intervals.py``
    gives them)."""
    if a.shape[1] != b.shape[1] or a.shape[1] < 2:
        raise ValueError(f"the two cells need the same pairs (at least 2): shapes {a.shape} and {b.shape}")
    pairs = a.shape[1]
    parts = [_residual_ms(y) for y in (a, b)]
    dof = sum(d for _, d in parts)
    residual = sum(ms * d for ms, d in parts) / dof if dof else 0.0
    seed_parts = [(float(np.var(y.mean(axis=1), ddof=1)), y.shape[0] - 1) for y in (a, b) if y.shape[0] > 1]
    seed_dof = sum(d for _, d in seed_parts)
    seed = max(0.0, sum(v * d for v, d in seed_parts) / seed_dof - residual / pairs) if seed_dof else 0.0
    delta = a.mean(axis=0) - b.mean(axis=0)
    pair_cell = max(0.0, (float(np.var(delta, ddof=1)) - residual * (1 / a.shape[0] + 1 / b.shape[0])) / 2)
    return Components(seed, pair_cell, residual, (a.shape[0], b.shape[0]), pairs, float(a.mean() - b.mean()))


def _z(power: float, alpha: float) -> float:
    return float(norm.ppf(1 - alpha / 2) + norm.ppf(power))


def detectable(c: Components, seeds: int, pairs: int | None = None, power: float = 0.8, alpha: float = 0.05) -> float:
    """The smallest difference detected with ``power`` at ``alpha`` by ``seeds`` replicates on ``pairs`` pairs."""
    return _z(power, alpha) * c.standard_error(seeds, pairs)


def replicates_needed(c: Components, delta: float, pairs: int | None = None, power: float = 0.8,
                      alpha: float = 0.05, most: int = 10_000) -> int | None:
    """Seeds per cell to detect ``delta``, or None when no number of seeds does on these pairs (the pairs'
    own term alone is too large: more pairs are needed)."""
    for seeds in range(2, most + 1):
        if detectable(c, seeds, pairs, power, alpha) <= delta:
            return seeds
    return None


def pairs_needed(c: Components, delta: float, seeds: int, power: float = 0.8, alpha: float = 0.05,
                 most: int = 10_000_000) -> int | None:
    """Test pairs to detect ``delta`` with ``seeds`` seeds per cell, or None when the seeds' term alone is too
    large (more seeds are needed)."""
    budget = (delta / _z(power, alpha)) ** 2 - 2 * c.seed / seeds
    per_pair = 2 * c.pair_cell + 2 * c.residual / seeds
    if budget <= 0:
        return None
    needed = max(2, math.ceil(per_pair / budget)) if per_pair > 0 else 2
    return needed if needed <= most else None
