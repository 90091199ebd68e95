"""Intervals for the sweep report: per-pair test values of every replicate of a cell (``test_pairs.csv`` in each
trial's run folder) resampled over seeds and pairs (``hykey_lit.metrics.intervals``)."""

from __future__ import annotations

import csv
import functools
from pathlib import Path

import numpy as np
from optuna.trial import FrozenTrial

from ..metrics.intervals import Interval, hierarchical_bootstrap, pair_kind, pair_value, paired_difference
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


def shared_values(metric: ReportMetric, *cells: list[FrozenTrial]) -> list[np.ndarray] | None:
    """Per cell a (replicates, pairs) array of the metric's per-pair values (times its scale), on the pairs every
    replicate of every cell was tested on; None when a run kept no per-pair values or the metric is no mean
    over pairs."""
    kind = pair_kind(metric.key)
    runs = [[read_pairs(t) for t in trials] for trials in cells]
    if kind is None or any(not r or any(x is None for x in r) for r in runs):
        return None
    keys = sorted(set.intersection(*(set(x) for r in runs for x in r)))
    keys = [k for k in keys if k[0] == kind]
    if not keys:
        return None
    return [np.array([[pair_value(metric.key, x[k]) for k in keys] for x in r]) * metric.scale for r in runs]


def cell_interval(metric: ReportMetric, trials: list[FrozenTrial]) -> Interval | None:
    values = shared_values(metric, trials)
    return None if values is None else hierarchical_bootstrap(values[0])


def difference_interval(metric: ReportMetric, a: list[FrozenTrial], b: list[FrozenTrial]) -> Interval | None:
    values = shared_values(metric, a, b)
    return None if values is None else paired_difference(*values)
