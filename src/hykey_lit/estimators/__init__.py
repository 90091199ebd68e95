"""Robust estimators behind one interface (``base.RelativePoseEstimator``), chosen by name: ``opencv`` (USAC-MAGSAC,
the reference's, the default) and ``poselib``. A new estimator is a file here and a line in ``POSE_ESTIMATORS``."""

from __future__ import annotations

from collections.abc import Callable

from ..config_checks import ConfigError
from .base import MIN_MATCHES, Pose, RelativePoseEstimator
from .opencv import OpenCVEssential, ransac_homography

DEFAULT_POSE_ESTIMATOR = "opencv"
DEFAULT_POSE_THRESHOLD_PX = 1.0


def _poselib(threshold_px: float) -> RelativePoseEstimator:
    from .poselib_pose import PoseLibEssential

    return PoseLibEssential(threshold_px=threshold_px)


POSE_ESTIMATORS: dict[str, Callable[[float], RelativePoseEstimator]] = {
    "opencv": lambda threshold_px: OpenCVEssential(threshold_px=threshold_px),
    "poselib": _poselib,
}


def pose_estimator(name: str = DEFAULT_POSE_ESTIMATOR, threshold_px: float = DEFAULT_POSE_THRESHOLD_PX,
                   key: str = "--estimator") -> RelativePoseEstimator:
    """The estimator called ``name``; an unknown name, a threshold <= 0 or a missing library is a ConfigError
    naming ``key``."""
    if name not in POSE_ESTIMATORS:
        raise ConfigError(f"{key} {name!r}: not an estimator; choose one of {', '.join(sorted(POSE_ESTIMATORS))}")
    if not threshold_px > 0:
        raise ConfigError(f"{key} threshold {threshold_px:g}: must be > 0 px")
    try:
        return POSE_ESTIMATORS[name](float(threshold_px))
    except ImportError as exc:
        raise ConfigError(f"{key} {name!r} needs {exc.name}: pip install -e \".[{name}]\"") from exc


__all__ = ["DEFAULT_POSE_ESTIMATOR", "DEFAULT_POSE_THRESHOLD_PX", "MIN_MATCHES", "POSE_ESTIMATORS", "OpenCVEssential",
           "Pose", "RelativePoseEstimator", "pose_estimator", "ransac_homography"]
