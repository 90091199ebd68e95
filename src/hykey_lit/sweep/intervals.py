"""Intervals for the sweep report: per-pair test values of every replicate of a cell (``test_pairs.csv`` in each
trial's run folder) resampled over seeds and pairs (``hykey_lit.metrics.intervals``)."""

from __future__ import annotations

import csv
import functools
from pathlib import Path

import numpy as np
from optuna.trial import FrozenTrial

from ..metrics.intervals import Interval, pair_kind, pair_value, runs_difference, runs_interval, stack_shared
from .spec import ReportMetric, SweepSpecError

PairKey = tuple[str, str, str, str]  # kind, source, scene, frame0


@functools.lru_cache(maxsize=256)
def _read(path: str, mtime_ns: int) -> dict[PairKey, dict[str, str]]:
    """One file read once per report (keyed on its modification time, so a rewritten file is read again)."""
    try:
        with open(path, newline="") as f:
            return {(r["kind"], r["source"], r["scene"], r["frame0"]): r for r in csv.DictReader(f)}
    except (KeyError, UnicodeDecodeError, csv.Error) as err:  # a run folder is data like the study naming it
        raise SweepSpecError(f"{path}: not a per-pair test file of fit ({type(err).__name__}: "
                             f"{' '.join(str(err).split())[:120]})") from None


def read_pairs(trial: FrozenTrial) -> dict[PairKey, dict[str, str]] | None:
    """The trial's per-pair test values, or None when its run kept none."""
    run_dir = trial.user_attrs.get("run_dir")
    path = Path(run_dir) / "test_pairs.csv" if run_dir else None
    if path is None or not path.is_file():
        return None
    return _read(str(path), path.stat().st_mtime_ns)


def _pair_values(metric: ReportMetric, table: dict[PairKey, dict[str, str]]) -> dict[PairKey, float]:
    """One run's {pair: value} of the metric, times its scale, on the pairs of the metric's kind."""
    kind = pair_kind(metric.key)
    return {k: value * metric.scale for k, row in table.items()
            if k[0] == kind and (value := pair_value(metric.key, row)) is not None}


def _runs(metric: ReportMetric, trials: list[FrozenTrial]) -> list[dict[PairKey, float]] | None:
    """Every replicate's per-pair values; None when a run kept none or the metric is no mean over pairs."""
    tables = [read_pairs(t) for t in trials]
    if pair_kind(metric.key) is None or not tables or any(t is None for t in tables):
        return None
    return [_pair_values(metric, t) for t in tables]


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
