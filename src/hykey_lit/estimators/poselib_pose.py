"""PoseLib's relative pose: LO-RANSAC over the five-point solver with a final non-linear refinement, thresholded on
the Sampson error in pixels. glue-factory measures it > 10 AUC points above OpenCV on MegaDepth-1500; here it is a
named alternative to the reference's OpenCV (``--estimator poselib``). ``pip install poselib`` (the ``[poselib]``
extra)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .base import MIN_MATCHES, Pose


def _camera(k: np.ndarray) -> dict[str, object]:
    # PoseLib's pinhole model needs a size only for its own bookkeeping; the principal point doubles it
    return {"model": "PINHOLE", "width": int(2 * k[0, 2]), "height": int(2 * k[1, 2]),
            "params": [float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])]}


@dataclass(frozen=True)
class PoseLibEssential:
    threshold_px: float = 1.0
    seed: int = 0  # PoseLib's RANSAC is seeded: the same matches give the same pose
    name: str = "poselib"

    def __post_init__(self) -> None:
        import poselib  # noqa: F401 - fail at choice time, not in the first pair's thread

    def __call__(self, m0: np.ndarray, m2: np.ndarray, k0: np.ndarray, k2: np.ndarray) -> Pose | None:
        import poselib

        if len(m0) < MIN_MATCHES:
            return None
        pose, info = poselib.estimate_relative_pose(
            np.asarray(m0, np.float64), np.asarray(m2, np.float64), _camera(np.asarray(k0, np.float64)),
            _camera(np.asarray(k2, np.float64)), {"max_epipolar_error": float(self.threshold_px), "seed": self.seed},
            {})
        if not info.get("num_inliers") or not np.isfinite(pose.R).all():
            return None
        t = np.asarray(pose.t, np.float64)
        norm = float(np.linalg.norm(t))
        return (np.asarray(pose.R, np.float64), t / norm) if norm > 0 else None

    def describe(self) -> dict[str, object]:
        return asdict(self)
