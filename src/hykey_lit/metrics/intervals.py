"""Confidence intervals for test metrics that account for both training seeds and test pairs.

A cell of an ablation is trained with S seeds and each run is tested on the same P pairs: a (S, P) array of
per-pair values (e.g. MMA@3 of each pair, or 1 where the pose error is <= 10 deg). The hierarchical bootstrap
resamples seeds with replacement, then pairs with replacement (the same pair draw for every seed of a resample:
the pairs are shared), and takes the statistic (default: the mean) of each resample; the interval is the
percentile interval of those. A paired difference of two cells draws the pairs once for both (they were
tested on the same pairs) and the seeds of each cell independently. scipy's ``bootstrap`` resamples one level
only, hence these few lines.

Resampling S seeds underestimates the seed-to-seed variance by (S - 1) / S, which matters at 2-3 seeds: the
resampled statistics' deviations from the estimate are scaled by sqrt(S / (S - 1)). Coverage measured on
simulated pairs of identical cells (3 seeds x 100 pairs, pair effect sd 0.2, per-run noise 0.1, 300
experiments, ``tests/test_intervals.py``): 0.97 with a seed effect of sd 0.02, 0.89 when the seed effect is
sd 0.05 (half the noise; 0.89-0.91 over two sets of 300) - with so few seeds no interval is exact; more
replicates are the remedy.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from .auc import threshold_auc
from .planar import THRESHOLDS

T = TypeVar("T")

Statistic = Callable[[np.ndarray], np.ndarray]  # (R, S, P) resampled values -> (R,) one value per resample


@dataclass(frozen=True)
class Interval:
    estimate: float  # the statistic of the data as measured
    low: float
    high: float

    @property
    def half_width(self) -> float:
        return 0.5 * (self.high - self.low)

    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0

    def as_difference(self) -> str:
        """A difference as the tables print it: ``+1.54 [+0.85, +2.14]``, with " tie" where it holds zero."""
        return f"{self.estimate:+.2f} [{self.low:+.2f}, {self.high:+.2f}]" + ("" if self.excludes_zero() else " tie")


def _mean(values: np.ndarray) -> np.ndarray:
    return values.mean(axis=(-2, -1))


def _as_runs(values: np.ndarray) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[None]
    if v.ndim != 2 or v.size == 0:
        raise ValueError(f"expected (seeds, pairs) values, got shape {v.shape}")
    return v


def _interval(estimate: float, samples: np.ndarray, confidence: float, seeds: int) -> Interval:
    inflate = np.sqrt(seeds / (seeds - 1)) if seeds > 1 else 1.0
    tail = 100 * (1 - confidence) / 2
    low, high = estimate + inflate * (np.percentile(samples, [tail, 100 - tail]) - estimate)
    return Interval(float(estimate), float(low), float(high))


def hierarchical_bootstrap(values: np.ndarray, statistic: Statistic = _mean, resamples: int = 2000,
                           confidence: float = 0.95, seed: int = 0) -> Interval:
    """Interval of ``statistic`` over (seeds, pairs) ``values`` (a 1-D array is one seed)."""
    v = _as_runs(values)
    rng = np.random.default_rng(seed)
    s, p = v.shape
    seeds = rng.integers(0, s, size=(resamples, s))
    pairs = rng.integers(0, p, size=(resamples, p))
    drawn = v[seeds[:, :, None], pairs[:, None, :]]  # (R, S, P)
    return _interval(float(statistic(v[None])[0]), statistic(drawn), confidence, s)


def paired_difference(a: np.ndarray, b: np.ndarray, statistic: Statistic = _mean, resamples: int = 2000,
                      confidence: float = 0.95, seed: int = 0) -> Interval:
    """Interval of statistic(a) - statistic(b) for two cells tested on the same pairs (columns align)."""
    va, vb = _as_runs(a), _as_runs(b)
    if va.shape[1] != vb.shape[1]:
        raise ValueError(f"paired cells need the same test pairs, got {va.shape[1]} and {vb.shape[1]}")
    rng = np.random.default_rng(seed)
    p = va.shape[1]
    pairs = rng.integers(0, p, size=(resamples, p))
    seeds_a = rng.integers(0, va.shape[0], size=(resamples, va.shape[0]))
    seeds_b = rng.integers(0, vb.shape[0], size=(resamples, vb.shape[0]))
    diff = statistic(va[seeds_a[:, :, None], pairs[:, None, :]]) - statistic(vb[seeds_b[:, :, None],
                                                                             pairs[:, None, :]])
    estimate = float(statistic(va[None])[0] - statistic(vb[None])[0])
    return _interval(estimate, diff, confidence, min(va.shape[0], vb.shape[0]))


def pair_value(key: str, row: dict[str, str]) -> float | None:
    """One pair's value of a metric whose mean over pairs is the metric, from a per-pair row (``test_pairs.csv``
    of fit, ``planar.csv`` / ``pose.csv`` of evaluate): ``planar/<m>@<t>`` and ``planar/<m>_auc`` as fractions
    (the trapezoid is linear: the mean of per-pair AUCs is the AUC of the means), ``pose/maa@<t>`` as 0 / 1,
    ``planar/loc@<t>`` in px (None for a pair without correct matches).
    None for a metric that is no mean over pairs (the literature pose AUC, the corner-error AUC)."""
    key = key.removeprefix("test/")
    if m := re.fullmatch(r"planar/(rep|ms|mma|mha)@([\d.]+)", key):
        return float(row[f"{m[1]}@{float(m[2]):g}"])
    if m := re.fullmatch(r"planar/(rep|ms|mma|mha)_auc", key):
        return threshold_auc([float(row[f"{m[1]}@{t:g}"]) for t in THRESHOLDS], THRESHOLDS)
    if m := re.fullmatch(r"pose/maa@([\d.]+)", key):
        return float(float(row["error_deg"]) <= float(m[1]))
    if re.fullmatch(r"planar/loc(_median|_dx|_dy)?@[\d.]+", key):  # px; a pair without correct matches has none
        value = float(row[key.removeprefix("planar/")])
        return value if math.isfinite(value) else None
    return None


def pair_kind(key: str) -> str | None:
    """Which pairs a metric is measured on: ``planar`` or ``pose`` (None: no per-pair metric)."""
    key = key.removeprefix("test/")
    return "planar" if key.startswith("planar/") else "pose" if key.startswith("pose/maa@") else None


def significant_leads(ranked: Sequence[T], lead: Callable[[T, T], Interval | None]) -> tuple[T | None, T | None]:
    """For items ranked best first: the first if its paired lead over the second excludes zero (``lead(a, b)``
    is the interval of a - b), and the second if its lead over the third does too; a lead inside the noise is a
    tie and names nothing (and no second without a first)."""
    out: list[T | None] = []
    for i in range(2):
        interval = lead(ranked[i], ranked[i + 1]) if i + 1 < len(ranked) else None
        out.append(ranked[i] if interval is not None and interval.low > 0 else None)
    return out[0], out[1] if out[0] is not None else None


# -- runs of per-pair values: one dict per run, {pair id: value} ------------------------------------------------
PairValues = dict[tuple[str, ...], float]


def stack_shared(*groups: Sequence[PairValues]) -> list[np.ndarray] | None:
    """Per group a (runs, pairs) array of its runs' values on the pairs every run of every group has, in the
    order of the sorted pair ids; None where no pair is shared. The one way ``evaluate --compare`` and the
    sweeps' report line their runs up."""
    runs = [run for group in groups for run in group]
    keys = sorted(set.intersection(*(set(run) for run in runs))) if runs else []
    if not keys:
        return None
    return [np.array([[run[k] for k in keys] for run in group]) for group in groups]


def runs_interval(runs: Sequence[PairValues]) -> Interval | None:
    """The mean's interval over the runs (seeds) and the pairs they share."""
    stacked = stack_shared(runs)
    return None if stacked is None else hierarchical_bootstrap(stacked[0])


def runs_difference(a: Sequence[PairValues], b: Sequence[PairValues]) -> Interval | None:
    """The paired difference of two groups of runs on the pairs all of them share."""
    stacked = stack_shared(a, b)
    return None if stacked is None else paired_difference(*stacked)
