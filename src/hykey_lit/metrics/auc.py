"""Areas under metric-versus-threshold curves (SPEC Part C 5)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def threshold_auc(values: Sequence[float], thresholds: Sequence[float]) -> float:
    """Trapezoidal area under value(threshold) divided by (tau_n - tau_1), in %."""
    t = np.asarray(thresholds, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if len(t) < 2:
        return float(100 * v[0]) if len(v) else 0.0
    return float(100 * np.trapezoid(v, t) / (t[-1] - t[0]))


def pose_auc(errors: Sequence[float], threshold: float) -> float:
    """Integrated pose AUC: the success curve sampled at 0, 1, ..., threshold degrees, trapezoid / threshold, %."""
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        return 0.0
    taus = np.arange(0, int(threshold) + 1, dtype=np.float64)
    success = (e[None, :] <= taus[:, None]).mean(axis=1)
    return float(100 * np.trapezoid(success, taus) / threshold)
