"""Exact correspondences of real (non-planar) pairs from ground-truth depth and poses (synthetic data):
the precision and recall of a detector's matches, which the paper's real data cannot measure."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..data.formats.scene import Scene
from ..geometry.camera import project_with_depth


def visible_in(depth2: np.ndarray, points: np.ndarray, z: np.ndarray, tolerance: float = 0.02) -> np.ndarray:
    """Points (with their z in view 2) inside view 2 and not occluded there (depth agrees within 2%)."""
    h, w = depth2.shape
    inside = (points[:, 0] >= 0) & (points[:, 0] <= w - 1) & (points[:, 1] >= 0) & (points[:, 1] <= h - 1) & (z > 0)
    u = np.clip(np.round(points[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.round(points[:, 1]).astype(int), 0, h - 1)
    seen = depth2[v, u]
    return inside & (seen > 0) & (np.abs(seen - z) <= tolerance * np.maximum(z, 1e-9))


def exact_match_precision_recall(scene: Scene, record: dict[str, Any], matches: np.ndarray,
                                 threshold: float = 3.0) -> dict[str, float]:
    """Precision: matches whose view-2 point lies within ``threshold`` px of the true projection, among
    matches with known geometry. Recall: those correct matches over the view-0 keypoints that have a view-2
    keypoint within ``threshold`` px of their true, visible projection. Localisation: the mean distance (px) of
    the correct matches' view-2 points from the true projections (NaN without a correct match)."""
    depth0 = scene.depth(scene.frame_ids.index(record["frame0"]))
    depth2 = scene.depth(scene.frame_ids.index(record["frame2"]))
    kp0, kp2 = record["pred"][0]["keypoints"], record["pred"][2]["keypoints"]
    proj, z, known = project_with_depth(kp0, depth0, record["K0"], record["K2"], record["R_02"], record["t_02"])
    visible = known & visible_in(depth2, proj, z)
    if len(kp2) and len(kp0):
        nearest = np.linalg.norm(proj[:, None] - kp2[None], axis=-1).min(axis=1)
    else:
        nearest = np.full(len(kp0), np.inf)
    possible = visible & (nearest <= threshold)
    if len(matches):
        i, j = matches[:, 0], matches[:, 1]
        err = np.linalg.norm(proj[i] - kp2[j], axis=1)
        judged = visible[i]
        correct = judged & (err <= threshold)
        precision = float(correct.sum() / max(judged.sum(), 1))
        recall = float(correct.sum() / max(possible.sum(), 1))
        loc = float(err[correct].mean()) if correct.any() else float("nan")
    else:
        precision = recall = 0.0
        loc = float("nan")
    return {"exact_precision": precision, "exact_recall": recall, "exact_possible": int(possible.sum()),
            "exact_loc": loc}
