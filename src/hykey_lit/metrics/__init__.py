"""Evaluation metrics shared by validation in ``fit`` and by ``evaluate``."""

from .auc import pose_auc, threshold_auc
from .matching import mutual_nearest_matches
from .planar import THRESHOLDS, PlanarMetrics, planar_pair_metrics
from .pose import POSE_THRESHOLDS, PoseMetrics, estimate_relative_pose, pair_pose_error, pose_error

__all__ = [
    "POSE_THRESHOLDS", "THRESHOLDS", "PlanarMetrics", "PoseMetrics", "estimate_relative_pose",
    "mutual_nearest_matches", "pair_pose_error", "planar_pair_metrics", "pose_auc", "pose_error",
    "threshold_auc",
]
