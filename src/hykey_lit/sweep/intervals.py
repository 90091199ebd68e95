"""Intervals for the sweep report: per-pair test values of every replicate of a cell (``test_pairs.csv`` in each
trial's run folder) resampled over seeds and pairs (``hykey_lit.metrics.intervals``)."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
from optuna.trial import FrozenTrial

from ..metrics import THRESHOLDS, threshold_auc
from ..metrics.intervals import Interval, hierarchical_bootstrap, paired_difference
from .spec import ReportMetric

PairKey = tuple[str, str, str, str]  # kind, source, scene, frame0


def read_pairs(trial: FrozenTrial) -> dict[PairKey, dict[str, str]] | None:
    """The trial's per-pair test values, or None when its run kept none."""
    run_dir = trial.user_attrs.get("run_dir")
    path = Path(run_dir) / "test_pairs.csv" if run_dir else None
    if path is None or not path.is_file():
        return None
    with open(path, newline="") as f:
        return {(r["kind"], r["source"], r["scene"], r["frame0"]): r for r in csv.DictReader(f)}


def pair_values(metric: ReportMetric, rows: dict[PairKey, dict[str, str]], keys: list[PairKey]) -> np.ndarray | None:
    """One value per pair whose mean is the metric (times its scale), or None for a metric that is no mean over
    pairs (the literature pose AUC, the corner-error AUC)."""
    planar = re.fullmatch(r"test/planar/(rep|ms|mma|mha)@([\d.]+)", metric.key)
    auc = re.fullmatch(r"test/planar/(rep|ms|mma|mha)_auc", metric.key)
    maa = re.fullmatch(r"test/pose/maa@([\d.]+)", metric.key)
    if planar:
        column = f"{planar[1]}@{float(planar[2]):g}"
        return np.array([float(rows[k][column]) for k in keys if k[0] == "planar"]) * metric.scale
    if auc:  # the trapezoid is linear: the mean of per-pair AUCs is the AUC of the means
        return np.array([threshold_auc([float(rows[k][f"{auc[1]}@{t:g}"]) for t in THRESHOLDS], THRESHOLDS)
                         for k in keys if k[0] == "planar"]) * metric.scale
    if maa:
        return np.array([float(float(rows[k]["pose_error_deg"]) <= float(maa[1])) for k in keys
                         if k[0] == "pose"]) * metric.scale
    return None


def cell_values(metric: ReportMetric, trials: list[FrozenTrial]) -> np.ndarray | None:
    """(replicates, pairs) values of a cell on the pairs every replicate was tested on, or None."""
    runs = [read_pairs(t) for t in trials]
    if not runs or any(r is None for r in runs):
        return None
    keys = sorted(set.intersection(*(set(r) for r in runs)))
    per_run = [pair_values(metric, r, keys) for r in runs]
    if any(v is None or v.size == 0 for v in per_run):
        return None
    return np.stack(per_run)


def aligned(metric: ReportMetric, a: list[FrozenTrial], b: list[FrozenTrial]) -> tuple[np.ndarray, np.ndarray] | None:
    """Both cells' values on the pairs all their replicates share (for a paired difference)."""
    runs_a, runs_b = [read_pairs(t) for t in a], [read_pairs(t) for t in b]
    if not runs_a or not runs_b or any(r is None for r in runs_a + runs_b):
        return None
    keys = sorted(set.intersection(*(set(r) for r in runs_a + runs_b)))
    va = [pair_values(metric, r, keys) for r in runs_a]
    vb = [pair_values(metric, r, keys) for r in runs_b]
    if any(v is None or v.size == 0 for v in va + vb):
        return None
    return np.stack(va), np.stack(vb)


def cell_interval(metric: ReportMetric, trials: list[FrozenTrial]) -> Interval | None:
    values = cell_values(metric, trials)
    return None if values is None else hierarchical_bootstrap(values)


def difference_interval(metric: ReportMetric, a: list[FrozenTrial], b: list[FrozenTrial]) -> Interval | None:
    pair = aligned(metric, a, b)
    return None if pair is None else paired_difference(*pair)
