"""Mutual nearest neighbours: one batched implementation for ground-truth correspondences (pixel distances),
descriptor matching (cosine similarity) and binary descriptors (Hamming distance).

kornia's ``match_mnn`` works on one pair at a time with L2 distances; the losses need batches with masked
(infinite) entries and a threshold, so the rule is written out here once."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor


def mutual_nearest_indices(distance: Tensor, threshold: float = float("inf")) -> Tensor:
    """(B, N, M) distances -> (B, N) long: the column j that is row i's mutual nearest neighbour with
    distance < ``threshold``, or -1. Ties go to the lowest index (torch's argmin)."""
    b, n, m = distance.shape
    if n == 0 or m == 0:
        return torch.full((b, n), -1, dtype=torch.long, device=distance.device)
    best01 = distance.argmin(dim=2)
    best10 = distance.argmin(dim=1)
    back = best10.gather(1, best01)
    rows = torch.arange(n, device=distance.device).unsqueeze(0)
    close = distance.gather(2, best01.unsqueeze(2))[..., 0] < threshold
    return torch.where((back == rows) & close, best01, torch.full_like(best01, -1))


def mutual_nearest(distance: Tensor, threshold: float = float("inf")) -> Tensor:
    """(B, N, M) distances -> (B, N, M) bool mutual nearest neighbours below ``threshold``."""
    index = mutual_nearest_indices(distance, threshold)
    out = torch.zeros_like(distance, dtype=torch.bool)
    if out.numel():
        out.scatter_(2, index.clamp_min(0).unsqueeze(2), (index >= 0).unsqueeze(2))
    return out


def mutual_nearest_matches(desc0: Tensor, desc1: Tensor) -> Tensor:
    """(N, D), (M, D) unit descriptors -> (K, 2) index pairs (i, j) that are each other's best cosine match.

    Runs on the descriptors' device in float32 (no thresholds, as in the paper's evaluation)."""
    if desc0.shape[0] == 0 or desc1.shape[0] == 0:
        return torch.zeros(0, 2, dtype=torch.long, device=desc0.device)
    similarity = desc0.float() @ desc1.float().T
    index = mutual_nearest_indices(-similarity.unsqueeze(0))[0]
    rows = torch.nonzero(index >= 0)[:, 0]
    return torch.stack([rows, index[rows]], dim=1)


def hamming_distance(desc0: np.ndarray, desc1: np.ndarray) -> Tensor:
    """(N, B), (M, B) packed uint8 binary descriptors (ORB) -> (N, M) float32 Hamming distances."""
    bits0 = torch.from_numpy(np.unpackbits(np.ascontiguousarray(desc0, dtype=np.uint8), axis=1)).float()
    bits1 = torch.from_numpy(np.unpackbits(np.ascontiguousarray(desc1, dtype=np.uint8), axis=1)).float()
    return bits0 @ (1 - bits1).T + (1 - bits0) @ bits1.T
