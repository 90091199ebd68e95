"""OpenCV's estimators, as the reference evaluates (docs/protocol.md, Metrics): USAC-MAGSAC essential matrices on
normalised coordinates with recoverPose, and RANSAC homographies at whole-pixel thresholds. Both seed their random
generators per call, so their results do not depend on the thread that runs them."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np

from .base import MIN_MATCHES, Pose


@dataclass(frozen=True)
class OpenCVEssential:
    """The default: ``cv2.findEssentialMat(USAC_MAGSAC)`` then ``recoverPose`` on every candidate, the one with
    the most inliers kept. The threshold is ``threshold_px`` over the mean focal length (the SuperGlue convention
    the reference inherited)."""

    threshold_px: float = 1.0
    confidence: float = 0.99999
    name: str = "opencv"

    def __call__(self, m0: np.ndarray, m2: np.ndarray, k0: np.ndarray, k2: np.ndarray) -> Pose | None:
        if len(m0) < MIN_MATCHES:
            return None
        # float32 as the reference hands them to OpenCV (its keypoints and K are float32): MAGSAC's scores round
        # differently on float64 points and end at another model on some pairs
        m0, m2 = np.asarray(m0, np.float32), np.asarray(m2, np.float32)
        k0, k2 = np.asarray(k0, np.float32), np.asarray(k2, np.float32)
        n0 = (m0 - k0[[0, 1], [2, 2]]) / k0[[0, 1], [0, 1]]
        n2 = (m2 - k2[[0, 1], [2, 2]]) / k2[[0, 1], [0, 1]]
        thresh = float(self.threshold_px / np.mean([k0[0, 0], k2[1, 1], k0[0, 0], k2[1, 1]]))
        try:
            e, mask = cv2.findEssentialMat(n0, n2, np.eye(3), method=cv2.USAC_MAGSAC, prob=self.confidence,
                                           threshold=thresh)
        except cv2.error:
            return None
        if e is None or mask is None:
            return None
        best, best_inliers = None, -1
        for candidate in np.split(e, len(e) // 3):
            inliers, r, t, _ = cv2.recoverPose(candidate, n0, n2, np.eye(3), 1e9, mask=mask.copy())
            if inliers > best_inliers:
                best, best_inliers = (r, t[:, 0]), inliers
        return best

    def describe(self) -> dict[str, object]:
        return asdict(self)


def ransac_homography(src: np.ndarray, dst: np.ndarray, threshold_px: float, max_iters: int = 1500,
                      confidence: float = 0.995) -> np.ndarray | None:
    """OpenCV's RANSAC homography (the reference's settings for MHA), None on failure or a non-finite model."""
    est, _ = cv2.findHomography(src, dst, cv2.RANSAC, float(threshold_px), maxIters=max_iters, confidence=confidence)
    return est if est is not None and np.isfinite(est).all() else None
