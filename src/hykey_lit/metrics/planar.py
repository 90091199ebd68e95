"""Planar (synthetic homography) metrics: repeatability, matching score, MMA and MHA per threshold, and AUC
(SPEC Part B 6.1 with Part C 5: no diagonal hack in repeatability, AUC as trapezoid / threshold span)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch
from torch import Tensor
from torchmetrics import Metric

from ..data.homography import warp_points
from ..losses.correspondences import in_image, mutual_nearest
from .auc import threshold_auc
from .matching import mutual_nearest_matches

THRESHOLDS = (1.0, 3.0, 5.0, 10.0, 20.0)
PLANAR_KEYS = ("rep", "ms", "mma", "mha")


def planar_pair_metrics(kp0: Tensor, desc0: Tensor, kp1: Tensor, desc1: Tensor, h01: Tensor,
                        size: tuple[int, int], thresholds: Sequence[float] = THRESHOLDS,
                        matches: Tensor | None = None) -> dict[str, np.ndarray]:
    """Metrics of one image pair.

    Args:
        kp0, kp1: (N, 2), (M, 2) pixels; desc0, desc1: unit descriptors; h01: (3, 3) view 0 -> view 1.
        matches: (K, 2) index pairs, if the detector matches its own way (e.g. ORB's Hamming distance);
            default: mutual nearest neighbours of the cosine similarity.

    Returns:
        ``rep``, ``ms``, ``mma``, ``mha``: arrays over ``thresholds``; ``matches``: the number of MNN matches.
    """
    h, w = size
    n_t = len(thresholds)
    out = {k: np.zeros(n_t) for k in PLANAR_KEYS}
    kp0, kp1, h01 = kp0.double().cpu(), kp1.double().cpu(), h01.double().cpu()
    h10 = torch.linalg.inv(h01)
    w01 = warp_points(kp0[None], h01[None])[0]
    w10 = warp_points(kp1[None], h10[None])[0]
    cov0, cov1 = in_image(w01, h, w), in_image(w10, h, w)
    n_cov = 0.5 * (int(cov0.sum()) + int(cov1.sum()))
    if n_cov > 0 and cov0.any() and cov1.any():
        a, b = kp0[cov0], kp1[cov1]
        d = 0.5 * (torch.cdist(a, w10[cov1]) + torch.cdist(w01[cov0], b))
        mnn = mutual_nearest(d[None])[0]
        dist = d[mnn].numpy()
        out["rep"] = np.array([(dist <= t).sum() for t in thresholds]) / max(n_cov, 1)
    if matches is None:
        matches = mutual_nearest_matches(desc0.cpu(), desc1.cpu())
    matches = torch.as_tensor(matches, dtype=torch.long).reshape(-1, 2)
    out["matches"] = np.array([len(matches)])
    if len(matches) == 0:
        return out
    m0, m1 = kp0[matches[:, 0]], kp1[matches[:, 1]]
    proj = warp_points(m0[None], h01[None])[0]
    inb = in_image(proj, h, w)
    err = (proj - m1).norm(dim=1)[inb].numpy()
    inliers = np.array([(err <= t).sum() for t in thresholds], dtype=np.float64)
    out["ms"] = inliers / max(n_cov, 1)
    out["mma"] = inliers / max(len(matches), 1)
    if int(inb.sum()) >= 4:
        src, dst = m0[inb].numpy().astype(np.float32), m1[inb].numpy().astype(np.float32)
        corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=np.float64)
        true = _apply(h01.numpy(), corners)
        for k, t in enumerate(thresholds):
            est, _ = cv2.findHomography(src, dst, cv2.RANSAC, float(int(t)), maxIters=1500, confidence=0.995)
            if est is None or not np.isfinite(est).all():
                continue
            cerr = np.linalg.norm(_apply(est, corners) - true, axis=1)
            if cerr.mean() > max(5 * t, 50):
                continue
            out["mha"][k] = (cerr <= t).mean()
    return out


def _apply(h: np.ndarray, points: np.ndarray) -> np.ndarray:
    p = np.concatenate([points, np.ones((len(points), 1))], axis=1) @ h.T
    return p[:, :2] / p[:, 2:]


class PlanarMetrics(Metric):
    """Mean Rep / MS / MMA / MHA over pairs at each threshold, and their AUC; sum states, so DDP-correct."""

    full_state_update = False

    def __init__(self, thresholds: Sequence[float] = THRESHOLDS) -> None:
        super().__init__()
        self.thresholds = tuple(float(t) for t in thresholds)
        for key in PLANAR_KEYS:
            self.add_state(key, default=torch.zeros(len(self.thresholds), dtype=torch.float64),
                           dist_reduce_fx="sum")
        self.add_state("pairs", default=torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("matches", default=torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")

    def update_pair(self, result: dict[str, np.ndarray]) -> None:
        for key in PLANAR_KEYS:
            state = getattr(self, key)
            state += torch.as_tensor(result[key], dtype=torch.float64, device=state.device)
        self.pairs += 1
        self.matches += float(result["matches"][0])

    def update(self, kp0: Tensor, desc0: Tensor, kp1: Tensor, desc1: Tensor, h01: Tensor,
               size: tuple[int, int]) -> None:
        self.update_pair(planar_pair_metrics(kp0, desc0, kp1, desc1, h01, size, self.thresholds))

    def compute(self) -> dict[str, Tensor]:
        n = self.pairs.clamp_min(1)
        out: dict[str, Tensor] = {}
        for key in PLANAR_KEYS:
            means = getattr(self, key) / n
            for t, v in zip(self.thresholds, means):
                out[f"{key}@{t:g}"] = v
            out[f"{key}_auc"] = torch.tensor(threshold_auc(means.tolist(), self.thresholds), dtype=torch.float64)
        out["pairs"] = self.pairs
        out["matches_per_pair"] = self.matches / n
        return out
