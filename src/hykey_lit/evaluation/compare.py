"""Intervals for ``evaluate --compare``: every detector was run on the same pairs, so the per-pair values of its
``planar.csv`` / ``pose.csv`` give a 95% bootstrap interval per metric and paired differences between detectors
(``hykey_lit.metrics.intervals``; one run per detector, so only the pairs are resampled)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..metrics import THRESHOLDS, threshold_auc
from ..metrics.intervals import Interval, hierarchical_bootstrap, paired_difference

PerPair = dict[tuple[str, ...], float]


def _rows(path: Path) -> list[dict[str, str]]:
    if not path.is_file() or path.stat().st_size == 0:
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def per_pair(out_dir: Path, key: str) -> PerPair:
    """{pair id: value} of one table column (``planar/<m>_auc`` in %, ``pose/maa@t`` as 0 / 100)."""
    if key.startswith("planar/") and key.endswith("_auc"):
        metric = key[len("planar/"):-len("_auc")]
        return {(r["scene"], r["frame0"]): threshold_auc([float(r[f"{metric}@{t:g}"]) for t in THRESHOLDS],
                                                         THRESHOLDS)
                for r in _rows(out_dir / "planar.csv")}
    if key.startswith("pose/maa@"):
        tau = float(key.split("@")[1])
        return {(r["scene"], r["frame0"], r["frame2"]): 100.0 * (float(r["error_deg"]) <= tau)
                for r in _rows(out_dir / "pose.csv")}
    return {}


def interval(values: PerPair) -> Interval | None:
    return hierarchical_bootstrap(np.array(list(values.values()))) if values else None


def difference(a: PerPair, b: PerPair) -> Interval | None:
    """Paired on the pairs both detectors were evaluated on."""
    keys = sorted(set(a) & set(b))
    if not keys:
        return None
    return paired_difference(np.array([a[k] for k in keys]), np.array([b[k] for k in keys]))
