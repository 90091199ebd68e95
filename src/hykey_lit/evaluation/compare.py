"""Intervals for ``evaluate --compare``: every detector was run on the same pairs, so the per-pair values of its
``planar.csv`` / ``pose.csv`` give a 95% bootstrap interval per metric and paired differences between detectors
(``hykey_lit.metrics.intervals``). A detector given as several checkpoints (the seeds of one recipe) is a
(seeds, pairs) array: its seeds and the pairs are resampled; a single run resamples the pairs only."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..metrics.intervals import Interval, hierarchical_bootstrap, pair_kind, pair_value, paired_difference

PerPair = dict[tuple[str, ...], float]


def _rows(path: Path) -> list[dict[str, str]]:
    if not path.is_file() or path.stat().st_size == 0:
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def per_pair(out_dir: Path, key: str) -> PerPair:
    """{pair id: value} of one table column in percent, as the table shows it (``planar/<m>_auc`` 0-100,
    ``pose/maa@t`` 0 or 100)."""
    kind = pair_kind(key)
    if kind is None:
        return {}
    rows = _rows(out_dir / ("planar.csv" if kind == "planar" else "pose.csv"))
    scale = 100.0  # the files hold fractions
    ids = ("scene", "frame0") if kind == "planar" else ("scene", "frame0", "frame2")
    return {tuple(r[c] for c in ids): scale * value for r in rows if (value := pair_value(key, r)) is not None}


def _stacked(runs: list[PerPair], keys: list[tuple[str, ...]]) -> np.ndarray:
    return np.array([[run[k] for k in keys] for run in runs])


def _shared(*groups: list[PerPair]) -> list[tuple[str, ...]]:
    runs = [run for group in groups for run in group]
    return sorted(set.intersection(*(set(run) for run in runs))) if runs else []


def interval(runs: list[PerPair]) -> Interval | None:
    """Over the seeds (the runs) and the pairs every run was evaluated on."""
    keys = _shared(runs)
    return hierarchical_bootstrap(_stacked(runs, keys)) if keys else None


def difference(a: list[PerPair], b: list[PerPair]) -> Interval | None:
    """Paired on the pairs both detectors (all their runs) were evaluated on."""
    keys = _shared(a, b)
    if not keys:
        return None
    return paired_difference(_stacked(a, keys), _stacked(b, keys))
