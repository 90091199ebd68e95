"""Mutual nearest neighbours: one batched implementation for ground-truth correspondences (pixel distances),
descriptor matching (cosine similarity) and binary descriptors (Hamming distance).

kornia's ``match_mnn`` works on one pair at a time with L2 distances; the losses need batches with masked
(infinite) entries and a threshold, so the rule is written out here once."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor


def mutual_nearest_indices(distance: Tensor, threshold: float = float("inf")) -> Tensor:
    """(B, N, M) distances -> (B, N) long: the column j that is row i's mutual nearest neighbour with
    distance < ``threshold``, or -1. Ties go to the lowest index (the rule of ``mutual_nearest_blocks``)."""
    b, n, m = distance.shape
    out = torch.full((b, n), -1, dtype=torch.long, device=distance.device)
    for i, matrix in enumerate(distance):
        index, value = mutual_nearest_blocks(lambda r0, r1, d=matrix: d[r0:r1], n, m,
                                             device=distance.device)
        out[i] = torch.where(value < threshold, index, out[i])
    return out


def mutual_nearest(distance: Tensor, threshold: float = float("inf")) -> Tensor:
    """(B, N, M) distances -> (B, N, M) bool mutual nearest neighbours below ``threshold``."""
    index = mutual_nearest_indices(distance, threshold)
    out = torch.zeros_like(distance, dtype=torch.bool)
    if out.numel():
        out.scatter_(2, index.clamp_min(0).unsqueeze(2), (index >= 0).unsqueeze(2))
    return out


def mutual_nearest_blocks(block: Callable[[int, int], Tensor], n: int, m: int, largest: bool = False,
                          device: torch.device | None = None) -> tuple[Tensor, Tensor]:
    """Mutual nearest neighbours of an (N, M) matrix given a block at a time: ``block(r0, r1)`` -> (r1 - r0, M).

    Returns (N,) long, the mutual nearest column of each row or -1, and (N,) its value. The same answer as
    ``mutual_nearest_indices`` on the whole matrix (ties to the lowest index). On a CPU the blocks stay under
    1 MB: a whole 1024 x 1024 float32 matrix is a fresh 4 MB allocation per pair, which glibc and transparent
    huge pages fault in anew each time (5 ms against 0.9 ms for the product itself, measured with
    THP_MEM_ALLOC_ENABLE=1); on other devices one block."""
    device = device if device is not None else torch.device("cpu")
    if n == 0 or m == 0:
        return torch.full((n,), -1, dtype=torch.long, device=device), torch.zeros(n, device=device)
    rows = max(1, 2**18 // m) if device.type == "cpu" else n
    arg, extreme = (torch.argmax, torch.amax) if largest else (torch.argmin, torch.amin)
    # row numbers as floats, exact below 2**24, with n for "none": the float reduction of a masked copy finds a
    # column's first best row 2-3x faster on a 2-core CPU than argmin/argmax along dim 0 (a strided index
    # reduction), measured op by op
    row_number = torch.arange(rows, device=device, dtype=torch.float32)[:, None]
    none = torch.tensor(float(n), device=device)
    row_value, row_index, col_value, col_index = [], [], None, None
    for r0 in range(0, n, rows):
        values = block(r0, min(r0 + rows, n))
        index = arg(values, dim=1)  # the first best column of each row
        row_index.append(index)
        row_value.append(values.gather(1, index[:, None])[:, 0])
        cbest = extreme(values, dim=0)
        cindex = torch.where(values == cbest, row_number[:len(values)] + r0, none).amin(dim=0)
        if col_value is None:
            col_value, col_index = cbest, cindex
        else:  # a later block wins only when strictly better: ties stay with the lower row
            better = cbest > col_value if largest else cbest < col_value
            col_value = torch.where(better, cbest, col_value)
            col_index = torch.where(better, cindex, col_index)
    best01, value = torch.cat(row_index), torch.cat(row_value)
    mutual = col_index[best01] == torch.arange(n, device=best01.device, dtype=torch.float32)
    return torch.where(mutual, best01, torch.full_like(best01, -1)), value


def mutual_nearest_matches(desc0: Tensor, desc1: Tensor) -> Tensor:
    """(N, D), (M, D) unit descriptors -> (K, 2) index pairs (i, j) that are each other's best cosine match.

    Runs on the descriptors' device in float32 (no thresholds, as in the paper's evaluation)."""
    a, b = desc0.float(), desc1.float()
    bt = b.T.contiguous()
    buffer: list[Tensor] = []

    def similarity(r0: int, r1: int) -> Tensor:  # every block into one buffer: one allocation per pair
        if not buffer:
            buffer.append(torch.empty(r1 - r0, bt.shape[1], device=a.device))
        return torch.mm(a[r0:r1], bt, out=buffer[0][:r1 - r0])

    index, _ = mutual_nearest_blocks(similarity, a.shape[0], b.shape[0], largest=True, device=a.device)
    rows = torch.nonzero(index >= 0)[:, 0]
    return torch.stack([rows, index[rows]], dim=1)


def hamming_distance(desc0: np.ndarray, desc1: np.ndarray) -> Tensor:
    """(N, B), (M, B) packed uint8 binary descriptors (ORB) -> (N, M) float32 Hamming distances."""
    bits0 = torch.from_numpy(np.unpackbits(np.ascontiguousarray(desc0, dtype=np.uint8), axis=1)).float()
    bits1 = torch.from_numpy(np.unpackbits(np.ascontiguousarray(desc1, dtype=np.uint8), axis=1)).float()
    return bits0 @ (1 - bits1).T + (1 - bits0) @ bits1.T
