"""What a robust estimator is to the metrics: a named callable with its threshold, so that a second estimator is
a new file here, not an edit of the metrics (glue-factory keeps its estimators behind one interface too)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

Pose = tuple[np.ndarray, np.ndarray]  # (R, unit t) with X2 = R X0 + s t


class RelativePoseEstimator(Protocol):
    """(R, t) of the second camera from (N, 2) pixel matches and both intrinsics, or None when it fails."""

    name: str
    threshold_px: float

    def __call__(self, m0: np.ndarray, m2: np.ndarray, k0: np.ndarray, k2: np.ndarray) -> Pose | None: ...

    def describe(self) -> dict[str, object]:
        """What a run records of it (summary.json, the checkpoint, W&B)."""
        ...


MIN_MATCHES = 5  # the five-point problem's minimum: fewer is a failure for every estimator
