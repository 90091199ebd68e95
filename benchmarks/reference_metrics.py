"""The planar metrics computed the plain way, as an independent reference: every pair on the CPU in float64,
distance matrices by ``torch.cdist``, one RANSAC per threshold. The baseline of ``benchmarks/validation.py`` and
the reference that ``tests/test_metrics.py`` checks the device version against. Not used by the package."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch
from torch import Tensor


def _in_image(points: Tensor, height: int, width: int) -> Tensor:
    x, y = points[..., 0], points[..., 1]
    return (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)


def _warp(points: Tensor, homography: Tensor) -> Tensor:
    p = torch.cat([points, torch.ones_like(points[:, :1])], dim=1) @ homography.T
    return p[:, :2] / p[:, 2:]


def _mutual_nearest(distance: Tensor) -> Tensor:
    row = distance.argmin(dim=1, keepdim=True)
    col = distance.argmin(dim=0, keepdim=True)
    is_row_min = torch.zeros_like(distance, dtype=torch.bool).scatter_(1, row, True)
    is_col_min = torch.zeros_like(distance, dtype=torch.bool).scatter_(0, col, True)
    return is_row_min & is_col_min


def _descriptor_matches(desc0: Tensor, desc1: Tensor) -> Tensor:
    sim = desc0.float() @ desc1.float().T
    best01, best10 = sim.argmax(dim=1), sim.argmax(dim=0)
    i = torch.arange(desc0.shape[0])
    mutual = best10[best01] == i
    return torch.stack([i[mutual], best01[mutual]], dim=1)


def planar_pair_metrics_float64(kp0: Tensor, desc0: Tensor, kp1: Tensor, desc1: Tensor, h01: Tensor,
                                size: tuple[int, int], thresholds: Sequence[float],
                                matches: Tensor | None = None) -> dict[str, np.ndarray]:
    h, w = size
    out = {k: np.zeros(len(thresholds)) for k in ("rep", "ms", "mma", "mha")}
    kp0, kp1, h01 = kp0.double().cpu(), kp1.double().cpu(), h01.double().cpu()
    w01, w10 = _warp(kp0, h01), _warp(kp1, torch.linalg.inv(h01))
    cov0, cov1 = _in_image(w01, h, w), _in_image(w10, h, w)
    n_cov = 0.5 * (int(cov0.sum()) + int(cov1.sum()))
    if n_cov > 0 and cov0.any() and cov1.any():
        d = 0.5 * (torch.cdist(kp0[cov0], w10[cov1]) + torch.cdist(w01[cov0], kp1[cov1]))
        dist = d[_mutual_nearest(d)].numpy()
        out["rep"] = np.array([(dist <= t).sum() for t in thresholds]) / n_cov
    if matches is None:
        matches = _descriptor_matches(desc0.cpu(), desc1.cpu())
    matches = torch.as_tensor(matches, dtype=torch.long).reshape(-1, 2)
    out["matches"] = np.array([len(matches)])
    if len(matches) == 0:
        return out
    m0, m1 = kp0[matches[:, 0]], kp1[matches[:, 1]]
    proj = _warp(m0, h01)
    inb = _in_image(proj, h, w)
    err = (proj - m1).norm(dim=1)[inb].numpy()
    inliers = np.array([(err <= t).sum() for t in thresholds], dtype=np.float64)
    out["ms"] = inliers / max(n_cov, 1)
    out["mma"] = inliers / len(matches)
    if int(inb.sum()) >= 4:
        src, dst = m0[inb].numpy().astype(np.float32), m1[inb].numpy().astype(np.float32)
        corners = np.array([[0, 0, 1], [w - 1, 0, 1], [w - 1, h - 1, 1], [0, h - 1, 1]], dtype=np.float64)
        true = corners @ h01.numpy().T
        true = true[:, :2] / true[:, 2:]
        for k, t in enumerate(thresholds):
            est, _ = cv2.findHomography(src, dst, cv2.RANSAC, float(int(t)), maxIters=1500, confidence=0.995)
            if est is None or not np.isfinite(est).all():
                continue
            p = corners @ est.T
            cerr = np.linalg.norm(p[:, :2] / p[:, 2:] - true, axis=1)
            if cerr.mean() > max(5 * t, 50):
                continue
            out["mha"][k] = (cerr <= t).mean()
    return out
