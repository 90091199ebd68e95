"""Relative pose error of a pair (docs/protocol.md, Metrics; docs/decisions.md): the pose by a named estimator
(``hykey_lit.estimators``; OpenCV's USAC-MAGSAC by default), error max(R_err, folded t_err); a failure is 180 deg."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor
from torchmetrics import Metric

from ..estimators import OpenCVEssential, RelativePoseEstimator
from .auc import error_auc, pose_auc_1deg
from .states import concatenated

POSE_THRESHOLDS = (5.0, 10.0, 20.0)
FAILURE_DEG = 180.0
_DEFAULT = OpenCVEssential()


def estimate_relative_pose(m0: np.ndarray, m2: np.ndarray, k0: np.ndarray, k2: np.ndarray,
                           threshold_px: float = 1.0, confidence: float = 0.99999
                           ) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, unit t) with X2 = R X0 + s t from (N, 2) pixel matches by the default estimator (OpenCV's
    USAC-MAGSAC), or None when estimation fails."""
    return OpenCVEssential(threshold_px=threshold_px, confidence=confidence)(m0, m2, k0, k2)


def pose_error(r: np.ndarray, t: np.ndarray, r_gt: np.ndarray, t_gt: np.ndarray) -> float:
    """max(rotation error, translation-direction error folded to [0, 90]) in degrees."""
    cos_r = np.clip((np.trace(r @ r_gt.T) - 1) / 2, -1, 1)
    r_err = np.degrees(np.arccos(cos_r))
    cos_t = np.dot(t, t_gt) / max(np.linalg.norm(t) * np.linalg.norm(t_gt), 1e-12)
    t_err = np.degrees(np.arccos(np.clip(cos_t, -1, 1)))
    return float(max(r_err, min(t_err, 180 - t_err)))


def pair_pose_error(m0: np.ndarray, m2: np.ndarray, k0: np.ndarray, k2: np.ndarray, r_gt: np.ndarray,
                    t_gt: np.ndarray, estimator: RelativePoseEstimator | None = None) -> float:
    """Pose error of one pair by ``estimator`` (default: OpenCV's USAC-MAGSAC at 1 px); failures (too few
    matches, no pose, |t_gt| < 1e-6) give 180 deg."""
    if np.linalg.norm(t_gt) < 1e-6:
        return FAILURE_DEG
    pose = (estimator or _DEFAULT)(m0, m2, k0, k2)
    return FAILURE_DEG if pose is None else pose_error(pose[0], pose[1], r_gt, t_gt)


class PoseMetrics(Metric):
    """Per threshold tau: ``maa@tau``, the fraction of all pairs (failures included) with error <= tau (the
    paper's mAA, docs/protocol.md, Metrics ``pose_S``); ``auc_exact@tau``, the AUC that SuperGlue, LightGlue and
    glue-factory report; ``auc_1deg@tau``, the reference code's 1-degree trapezoid (see ``metrics.auc``).
    With no pairs every value is NaN: no pairs is not 0%."""

    full_state_update = False

    def __init__(self, thresholds: Sequence[float] = POSE_THRESHOLDS) -> None:
        super().__init__()
        self.thresholds = tuple(float(t) for t in thresholds)
        self.add_state("errors", default=[], dist_reduce_fx="cat")

    def update(self, errors: Tensor | Sequence[float]) -> None:
        self.errors.append(torch.as_tensor(errors, dtype=torch.float64, device=self.device).reshape(-1))

    def compute(self) -> dict[str, Tensor]:
        e = concatenated(self.errors).cpu().numpy()
        nan = float("nan")
        out: dict[str, Tensor] = {"pairs": torch.tensor(float(len(e)), dtype=torch.float64)}
        for t in self.thresholds:
            out[f"maa@{t:g}"] = torch.tensor(float((e <= t).mean()) if len(e) else nan, dtype=torch.float64)
            out[f"auc_exact@{t:g}"] = torch.tensor(error_auc(e, t), dtype=torch.float64)
            out[f"auc_1deg@{t:g}"] = torch.tensor(pose_auc_1deg(e, t), dtype=torch.float64)
        out["failures"] = torch.tensor(float((e >= FAILURE_DEG).sum()), dtype=torch.float64)
        return out
