"""Intervals for ``evaluate --compare``: every detector was run on the same pairs, so the per-pair values of its
``planar.csv`` / ``pose.csv`` (``metrics.pair_files``) give a 95% bootstrap interval per metric and paired
differences between detectors (``hykey_lit.metrics.intervals``). A detector given as several checkpoints (the
seeds of one recipe) is a (seeds, pairs) array: its seeds and the pairs are resampled; a single run resamples
the pairs only."""

from __future__ import annotations

from pathlib import Path

from ..metrics.intervals import PairValues, pair_kind
from ..metrics.names import MetricName
from ..metrics.pair_files import pair_values, read_pair_file

PerPair = PairValues


def per_pair(out_dir: Path, metric: MetricName) -> PerPair:
    """{pair id: value} of one table column in the table's unit (``planar/<m>_auc`` 0-100, ``pose/maa@t`` 0 or
    100, ``planar/loc@3`` px)."""
    kind = pair_kind(metric.key)
    if kind is None:
        return {}
    return pair_values(read_pair_file(out_dir / f"{kind}.csv"), metric.key, metric.scale)
