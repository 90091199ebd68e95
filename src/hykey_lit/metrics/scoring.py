"""One scoring core for every benchmark: validation, test and ``evaluate`` hand it their pairs.

A pair is submitted as it comes (MHA's RANSAC homographies, the repeatability on a CPU, and the pose pair's
USAC-MAGSAC run on the CPU thread pool meanwhile), and ``resolve`` waits for all of them in submission order,
updates the metric states each pair belongs to, and returns one row per pair: the caller's identity columns,
then ``matches``, then the metrics (``rep@1`` ... ``mha@20``, the localisation ``loc@3`` ... ``loc_dy@3`` in px;
``error_deg`` for a pose pair).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Future
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ..estimators import RelativePoseEstimator, pose_estimator
from .planar import LOC_PX, PLANAR_KEYS, THRESHOLDS, PendingPlanarPair, PlanarMetrics, submit_planar_pair
from .pose import PoseMetrics, pair_pose_error
from .threads import cpu_pool


class PairScores:
    """Submit planar and pose pairs, then ``resolve()`` them all (see the module docstring)."""

    def __init__(self, thresholds: Sequence[float] = THRESHOLDS, corner_error: bool = False,
                 estimator: RelativePoseEstimator | None = None) -> None:
        self.thresholds = tuple(thresholds)
        self.estimator = estimator or pose_estimator()  # the pose pairs' (``hykey_lit.estimators``)
        self.corner_error = corner_error  # a column of the planar rows (the test's per-pair table has it)
        self._planar: list[tuple[PendingPlanarPair, Sequence[PlanarMetrics], dict[str, Any]]] = []
        self._pose: list[tuple[Future[float], Sequence[PoseMetrics], dict[str, Any]]] = []

    def planar(self, kp0: Tensor, kp1: Tensor, h01: Tensor, size: tuple[int, int], states: Sequence[PlanarMetrics],
               descriptors: tuple[Tensor, Tensor] | None = None, matches: Tensor | None = None,
               **row: Any) -> None:
        """A planar pair (I0, I1 = H(I0)): its keypoints and either the descriptors (mutual nearest cosine
        matches, computed on their device while the repeatability runs) or the detector's own ``matches``."""
        d0, d1 = descriptors if descriptors is not None else (torch.zeros(0), torch.zeros(0))
        pending = submit_planar_pair(kp0, d0, kp1, d1, h01, size, self.thresholds, matches=matches)
        self._planar.append((pending, states, row))

    def pose(self, kp0: np.ndarray, kp2: np.ndarray, matches: np.ndarray, k0: np.ndarray, k2: np.ndarray,
             rotation: np.ndarray, translation: np.ndarray, states: Sequence[PoseMetrics], **row: Any) -> None:
        """A real pair (I0, I2) with its ground-truth relative pose and the matches (M, 2) between them."""
        future = cpu_pool().submit(pair_pose_error, kp0[matches[:, 0]], kp2[matches[:, 1]], k0, k2, rotation,
                                   translation, self.estimator)
        self._pose.append((future, states, {**row, "matches": len(matches)}))

    def resolve(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """(planar rows, pose rows), every state updated; the pairs are forgotten afterwards."""
        planar_rows = []
        for pending, states, row in self._planar:
            result = pending.result()
            for state in states:
                state.update_pair(result)
            extra = {"corner_error": float(result["corner_error"][0])} if self.corner_error else {}
            planar_rows.append({**row, "matches": int(result["matches"][0]), **extra,
                                **{f"{k}@{t:g}": float(v) for k in PLANAR_KEYS
                                   for t, v in zip(self.thresholds, result[k])},
                                **{f"{k}@{LOC_PX:g}": float(result[k][0])
                                   for k in ("loc", "loc_median", "loc_dx", "loc_dy")}})
        pose_rows = []
        for future, states, row in self._pose:
            error = future.result()
            for state in states:
                state.update([error])
            pose_rows.append({**row, "error_deg": error})
        self._planar, self._pose = [], []
        return planar_rows, pose_rows
