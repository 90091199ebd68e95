"""Mutual-nearest-neighbour matching of unit descriptors (no thresholds, as in the paper's evaluation)."""

from __future__ import annotations

import torch
from torch import Tensor


def mutual_nearest_matches(desc0: Tensor, desc1: Tensor) -> Tensor:
    """(N, D), (M, D) unit descriptors -> (K, 2) index pairs (i, j) that are each other's best cosine match."""
    if desc0.shape[0] == 0 or desc1.shape[0] == 0:
        return torch.zeros(0, 2, dtype=torch.long, device=desc0.device)
    sim = desc0.float() @ desc1.float().T
    best01 = sim.argmax(dim=1)
    best10 = sim.argmax(dim=0)
    i = torch.arange(desc0.shape[0], device=desc0.device)
    mutual = best10[best01] == i
    return torch.stack([i[mutual], best01[mutual]], dim=1)
