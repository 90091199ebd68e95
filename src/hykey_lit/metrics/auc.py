"""Areas under curves: metric versus pixel threshold (docs/decisions.md), and the two pose AUCs. Every AUC is a
fraction in [0, 1], as every rate a run writes (printed tables show them in percent, marked %).

- ``threshold_auc``: the paper's planar AUC, trapezoid under metric(tau) over tau_1..tau_n / (tau_n - tau_1).
- ``error_auc``: the AUC that SuperGlue, LightGlue and glue-factory report for pose and homography errors (their
  ``pose_auc``): the area under the recall curve drawn through the sorted errors, points (0, 0) and
  (e_(k), k / n), flat from the largest error below tau to tau, divided by tau.
- ``pose_auc_1deg``: the reference code's pose AUC (docs/protocol.md, Metrics): the success curve sampled at 0, 1, ...,
  tau degrees, trapezoid, divided by tau. It moves every error to the next whole degree minus 0.5, so an error
  of 0.1 deg scores 90% at tau = 5.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def threshold_auc(values: Sequence[float], thresholds: Sequence[float]) -> float:
    """Trapezoidal area under value(threshold) divided by (tau_n - tau_1), a fraction for fractional values."""
    t = np.asarray(thresholds, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if len(t) < 2:
        return float(v[0]) if len(v) else 0.0
    return float(np.trapezoid(v, t) / (t[-1] - t[0]))


def error_auc(errors: Sequence[float], threshold: float) -> float:
    """The literature's AUC of errors (pose in degrees, homography corner error in px) at ``threshold``, a fraction.

    Infinite errors (failures) count as errors above every threshold. An empty list gives NaN (no pairs is not
    0%)."""
    e = np.sort(np.asarray(errors, dtype=np.float64))
    if e.size == 0:
        return float("nan")
    recall = np.arange(1, e.size + 1, dtype=np.float64) / e.size
    below = int(np.searchsorted(e, threshold, side="left"))  # errors < threshold
    x = np.concatenate([[0.0], e[:below], [threshold]])
    y = np.concatenate([[0.0], recall[:below], [recall[below - 1] if below else 0.0]])
    return float(np.trapezoid(y, x) / threshold)


def pose_auc_1deg(errors: Sequence[float], threshold: float) -> float:
    """The reference code's pose AUC: success curve at 0, 1, ..., threshold degrees, trapezoid / threshold (a
    fraction)."""
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        return float("nan")
    taus = np.arange(0, int(threshold) + 1, dtype=np.float64)
    success = (e[None, :] <= taus[:, None]).mean(axis=1)
    return float(np.trapezoid(success, taus) / threshold)
