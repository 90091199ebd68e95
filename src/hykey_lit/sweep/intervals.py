"""Intervals for the sweep report: per-pair test values of every replicate of a cell (``test_pairs.csv`` in each
trial's run folder, read by ``metrics.pair_files``) resampled over seeds and pairs (``hykey_lit.metrics.intervals``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from optuna.trial import FrozenTrial

from ..metrics.intervals import Interval, PairValues, pair_kind, runs_difference, runs_interval, stack_shared
from ..metrics.pair_files import PairTable, pair_values, read_pair_file
from .spec import ReportMetric


def read_pairs(trial: FrozenTrial) -> PairTable | None:
    """The trial's per-pair test values, or None when its run kept none."""
    run_dir = trial.user_attrs.get("run_dir")
    path = Path(run_dir) / "test_pairs.csv" if run_dir else None
    if path is None or not path.is_file():
        return None
    return read_pair_file(path)


def _runs(metric: ReportMetric, trials: list[FrozenTrial]) -> list[PairValues] | None:
    """Every replicate's per-pair values; None when a run kept none or the metric is no mean over pairs."""
    tables = [read_pairs(t) for t in trials]
    if pair_kind(metric.key) is None or not tables or any(t is None for t in tables):
        return None
    return [pair_values(t, metric.key, metric.scale) for t in tables]


def shared_values(metric: ReportMetric, *cells: list[FrozenTrial]) -> list[np.ndarray] | None:
    """Per cell a (replicates, pairs) array of the metric's per-pair values (times its scale), on the pairs every
    replicate of every cell was tested on; None when a run kept no per-pair values or the metric is no mean
    over pairs."""
    runs = [_runs(metric, trials) for trials in cells]
    return None if any(r is None for r in runs) else stack_shared(*runs)


def cell_interval(metric: ReportMetric, trials: list[FrozenTrial]) -> Interval | None:
    runs = _runs(metric, trials)
    return None if runs is None else runs_interval(runs)


def difference_interval(metric: ReportMetric, a: list[FrozenTrial], b: list[FrozenTrial]) -> Interval | None:
    runs_a, runs_b = _runs(metric, a), _runs(metric, b)
    return None if runs_a is None or runs_b is None else runs_difference(runs_a, runs_b)
