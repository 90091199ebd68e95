"""Intervals for ``evaluate --compare``: every detector was run on the same pairs, so the per-pair values of its
``planar.csv`` / ``pose.csv`` give a 95% bootstrap interval per metric and paired differences between detectors
(``hykey_lit.metrics.intervals``). A detector given as several checkpoints (the seeds of one recipe) is a
(seeds, pairs) array: its seeds and the pairs are resampled; a single run resamples the pairs only."""

from __future__ import annotations

import csv
from pathlib import Path

from ..metrics.intervals import Interval, PairValues, pair_kind, pair_value, runs_difference, runs_interval

PerPair = PairValues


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


def interval(runs: list[PerPair]) -> Interval | None:
    """Over the seeds (the runs) and the pairs every run was evaluated on."""
    return runs_interval(runs)


def difference(a: list[PerPair], b: list[PerPair]) -> Interval | None:
    """Paired on the pairs both detectors (all their runs) were evaluated on."""
    return runs_difference(a, b)
