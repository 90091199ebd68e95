"""Evaluation metrics shared by validation in ``fit`` and by ``evaluate``."""

from ..geometry import match_mnn
from .auc import error_auc, pose_auc_1deg, threshold_auc
from .planar import (
    CORNER_THRESHOLDS,
    THRESHOLDS,
    PendingPlanarPair,
    PlanarMetrics,
    planar_pair_metrics,
    submit_planar_pair,
)
from .pose import POSE_THRESHOLDS, PoseMetrics, estimate_relative_pose, pair_pose_error, pose_error

__all__ = [
    "CORNER_THRESHOLDS", "POSE_THRESHOLDS", "THRESHOLDS", "PendingPlanarPair", "PlanarMetrics", "PoseMetrics",
    "error_auc", "estimate_relative_pose", "match_mnn", "pair_pose_error", "planar_pair_metrics",
    "pose_auc_1deg", "pose_error", "submit_planar_pair", "threshold_auc",
]
