"""Planar (synthetic homography) metrics: repeatability, matching score, MMA and MHA per threshold, their AUC
(SPEC Part B 6.1 with Part C 5: no diagonal hack in repeatability, AUC as trapezoid / threshold span), and the
AUC of the mean corner error that HPatches evaluations report.

Everything up to the matched keypoints runs on the keypoints' device in float32; only the matches go to the
CPU, for OpenCV's RANSAC."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch
from torch import Tensor
from torchmetrics import Metric

from ..geometry import in_image, invert_homography, mutual_nearest_blocks, mutual_nearest_matches, warp_points
from .auc import error_auc, threshold_auc
from .states import concatenated
from .threads import map_on_cpu_threads

THRESHOLDS = (1.0, 3.0, 5.0, 10.0, 20.0)
PLANAR_KEYS = ("rep", "ms", "mma", "mha")
# the AUC of the mean corner error of one RANSAC homography (3 px), at 1 / 3 / 5 px as in HPatches evaluations
CORNER_THRESHOLDS = (1.0, 3.0, 5.0)
CORNER_RANSAC_PX = 3


def _pixel_distance(a: Tensor, b: Tensor) -> Tensor:
    # exact differences: cdist's matrix-product shortcut loses ~5e-3 px at 500 px coordinates in float32
    return torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist")


def image_corners(height: int, width: int) -> np.ndarray:
    """(4, 2) the image's corner pixels (0, 0), (W-1, 0), (W-1, H-1), (0, H-1)."""
    return np.array([[0, 0], [width - 1, 0], [width - 1, height - 1], [0, height - 1]], dtype=np.float64)


def planar_pair_metrics(kp0: Tensor, desc0: Tensor, kp1: Tensor, desc1: Tensor, h01: Tensor,
                        size: tuple[int, int], thresholds: Sequence[float] = THRESHOLDS,
                        matches: Tensor | None = None) -> dict[str, np.ndarray]:
    """Metrics of one image pair.

    Args:
        kp0, kp1: (N, 2), (M, 2) pixels; desc0, desc1: unit descriptors; h01: (3, 3) view 0 -> view 1.
        matches: (K, 2) index pairs, if the detector matches its own way (e.g. ORB's Hamming distance);
            default: mutual nearest neighbours of the cosine similarity.

    Returns:
        ``rep``, ``ms``, ``mma``, ``mha``: arrays over ``thresholds``; ``matches``: the number of MNN matches;
        ``corner_error``: the mean corner error (px) of the homography estimated at 3 px, inf on failure.
    """
    h, w = size
    n_t = len(thresholds)
    out = {k: np.zeros(n_t) for k in PLANAR_KEYS}
    out["corner_error"] = np.array([np.inf])
    device = kp0.device
    kp0, kp1 = kp0.float(), kp1.float().to(device)
    h01 = h01.to(device, torch.float64)
    w01 = warp_points(kp0[None], h01[None])[0]
    w10 = warp_points(kp1[None], invert_homography(h01)[None])[0]
    cov0, cov1 = in_image(w01, h, w), in_image(w10, h, w)
    n0, n1 = int(cov0.sum()), int(cov1.sum())
    n_cov = 0.5 * (n0 + n1)
    taus = torch.tensor(thresholds, device=device, dtype=torch.float32)
    if n0 and n1:
        a, a_warped, b, b_warped = kp0[cov0], w01[cov0], kp1[cov1], w10[cov1]

        def distance(r0: int, r1: int) -> Tensor:  # d_ij = (|k0_i - H^-1 k1_j| + |H k0_i - k1_j|) / 2
            return _pixel_distance(a[r0:r1], b_warped).add_(_pixel_distance(a_warped[r0:r1], b)).mul_(0.5)

        index, value = mutual_nearest_blocks(distance, n0, n1, device=device)
        dist = value[index >= 0]
        out["rep"] = (dist[:, None] <= taus).sum(0).cpu().double().numpy() / n_cov
    if matches is None:
        matches = mutual_nearest_matches(desc0.to(device), desc1.to(device))
    matches = torch.as_tensor(matches, dtype=torch.long, device=device).reshape(-1, 2)
    out["matches"] = np.array([len(matches)])
    if len(matches) == 0:
        return out
    m0, m1 = kp0[matches[:, 0]], kp1[matches[:, 1]]
    proj = warp_points(m0[None], h01[None])[0]
    inb = in_image(proj, h, w)
    err = (proj - m1).norm(dim=1)[inb]
    inliers = (err[:, None] <= taus).sum(0).cpu().double().numpy()
    out["ms"] = inliers / max(n_cov, 1)
    out["mma"] = inliers / len(matches)
    src, dst = m0[inb].cpu().numpy(), m1[inb].cpu().numpy()
    if len(src) >= 4:
        true = _apply(h01.cpu().numpy(), image_corners(h, w))
        corner_errors = _corner_errors(src, dst, true, h, w, {int(t) for t in thresholds} | {CORNER_RANSAC_PX})
        for k, t in enumerate(thresholds):
            cerr = corner_errors[int(t)]
            if cerr is None or cerr.mean() > max(5 * t, 50):
                continue
            out["mha"][k] = (cerr <= t).mean()
        cerr = corner_errors[CORNER_RANSAC_PX]
        if cerr is not None:
            out["corner_error"] = np.array([cerr.mean()])
    return out


def _corner_errors(src: np.ndarray, dst: np.ndarray, true: np.ndarray, h: int, w: int,
                   thresholds_px: set[int]) -> dict[int, np.ndarray | None]:
    """Corner errors of the RANSAC homography at each whole-pixel threshold (None where estimation failed).

    The estimates are independent, so they run on the CPU threads of ``metrics.threads``; one after the other,
    the five of MHA took ~20% (0.5 px localisation noise) to ~50% (1 px) of a pair's metric time on 2 cores."""

    def at(threshold_px: int) -> np.ndarray | None:
        est, _ = cv2.findHomography(src, dst, cv2.RANSAC, float(threshold_px), maxIters=1500, confidence=0.995)
        if est is None or not np.isfinite(est).all():
            return None
        return np.linalg.norm(_apply(est, image_corners(h, w)) - true, axis=1)

    order = sorted(thresholds_px)
    return dict(zip(order, map_on_cpu_threads(at, order)))


def _apply(h: np.ndarray, points: np.ndarray) -> np.ndarray:
    p = np.concatenate([points, np.ones((len(points), 1))], axis=1) @ h.T
    return p[:, :2] / p[:, 2:]


class PlanarMetrics(Metric):
    """Mean Rep / MS / MMA / MHA over pairs at each threshold, their AUC, and the corner-error AUC; sum and
    concatenated states, so DDP-correct."""

    full_state_update = False

    def __init__(self, thresholds: Sequence[float] = THRESHOLDS) -> None:
        super().__init__()
        self.thresholds = tuple(float(t) for t in thresholds)
        for key in PLANAR_KEYS:
            self.add_state(key, default=torch.zeros(len(self.thresholds), dtype=torch.float64),
                           dist_reduce_fx="sum")
        self.add_state("pairs", default=torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("matches", default=torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("corner_errors", default=[], dist_reduce_fx="cat")

    def update_pair(self, result: dict[str, np.ndarray]) -> None:
        """Add one pair's ``planar_pair_metrics`` result (through ``update``, so that ``compute`` recomputes)."""
        self.update(result=result)

    def update(self, kp0: Tensor | None = None, desc0: Tensor | None = None, kp1: Tensor | None = None,
               desc1: Tensor | None = None, h01: Tensor | None = None, size: tuple[int, int] | None = None, *,
               result: dict[str, np.ndarray] | None = None) -> None:
        """One pair: its keypoints and descriptors (see ``planar_pair_metrics``), or an already computed
        ``result`` of ``planar_pair_metrics``."""
        if result is None:
            if kp0 is None or desc0 is None or kp1 is None or desc1 is None or h01 is None or size is None:
                raise ValueError("PlanarMetrics.update needs kp0, desc0, kp1, desc1, h01 and size, or result=")
            result = planar_pair_metrics(kp0, desc0, kp1, desc1, h01, size, self.thresholds)
        for key in PLANAR_KEYS:
            state = getattr(self, key)
            state += torch.as_tensor(result[key], dtype=torch.float64, device=state.device)
        self.pairs += 1
        self.matches += float(result["matches"][0])
        corner = result.get("corner_error", np.array([np.inf]))
        self.corner_errors.append(torch.as_tensor(corner, dtype=torch.float64, device=self.pairs.device).reshape(-1))

    def compute(self) -> dict[str, Tensor]:
        n = self.pairs.clamp_min(1)
        out: dict[str, Tensor] = {}
        for key in PLANAR_KEYS:
            means = getattr(self, key) / n
            for t, v in zip(self.thresholds, means):
                out[f"{key}@{t:g}"] = v
            out[f"{key}_auc"] = torch.tensor(threshold_auc(means.tolist(), self.thresholds), dtype=torch.float64)
        corner = concatenated(self.corner_errors).cpu().numpy()
        for t in CORNER_THRESHOLDS:
            out[f"h_auc@{t:g}"] = torch.tensor(error_auc(corner, t), dtype=torch.float64)
        out["pairs"] = self.pairs
        out["matches_per_pair"] = self.matches / n
        return out
