"""Mutual nearest neighbours, one public function per input, named as kornia names its rules:

- ``match_mnn(desc0, desc1)``: unit descriptors, by cosine similarity -> (K, 2) index pairs (evaluation, training
  figures, the learned detectors);
- ``mnn_of_distances(distance, threshold)``: a dense (..., N, M) distance matrix (pixels, Hamming) -> each row's
  mutual column or -1, and its distance (ground-truth correspondences, repeatability, ORB);
- ``mnn_of_sparse_distances(rows, cols, distance, n, m)``: the same rule on a sparse matrix's listed entries
  (the repeatability's KD-tree on a CPU).

Ties go to the lowest index everywhere. kornia's ``match_mnn`` works on one pair at a time with L2 distances; the
losses need batches with masked (infinite) entries and a threshold, so the rule is written out here once."""

from __future__ import annotations

import threading

import numpy as np
import torch
from torch import Tensor


def _first_best(values: Tensor, dim: int = -1, largest: bool = False) -> tuple[Tensor, Tensor]:
    """``argmin`` / ``argmax`` of ``values`` along ``dim`` with ties to the lowest index, and the extreme value.

    The same answer as ``torch.argmin`` / ``argmax`` (NaN aside: an unspecified index), found from segment
    extremes: the extreme of every run of entries, the first run that holds the overall extreme, then the first
    entry inside that run. On a CPU ``argmax`` across rows is a strided scalar loop while ``amax`` is vectorised:
    1024 x 1024 float32 from memory, 2 cores: down the columns 1.0 ms against ``argmax``'s 2.3-2.5 ms, along
    the rows 0.8-0.9 ms against 0.9-1.2 ms. On a GPU it is a handful of small kernels."""
    dim = dim % values.dim()
    n = values.shape[dim]
    extreme = torch.amax if largest else torch.amin
    if n == 0:
        shape = values.shape[:dim] + values.shape[dim + 1:]
        empty = torch.full(shape, -float("inf") if largest else float("inf"), dtype=values.dtype, device=values.device)
        return torch.zeros(shape, dtype=torch.long, device=values.device), empty
    w = min(_SEGMENT if values.stride(dim) == 1 else _STRIDED_SEGMENT, n)
    runs = n // w
    segments = extreme(values.narrow(dim, 0, runs * w).unflatten(dim, (runs, w)), dim=dim + 1)
    if runs * w < n:
        segments = torch.cat([segments, extreme(values.narrow(dim, runs * w, n - runs * w), dim=dim, keepdim=True)],
                             dim=dim)
    best = extreme(segments, dim=dim, keepdim=True)
    shape = [1] * values.dim()
    shape[dim] = -1
    # positions as floats (exact below 2**24) for a vectorised ``amin``; "none" past the end, for NaN rows
    order = torch.arange(max(segments.shape[dim], w), device=values.device, dtype=torch.float32).view(shape)
    run = torch.where(segments == best, order.narrow(dim, 0, segments.shape[dim]), float(segments.shape[dim]))
    run = run.amin(dim=dim, keepdim=True).long()
    inside = (run * w + order.narrow(dim, 0, w).long()).clamp_(max=n - 1)  # past the end: the last entry again
    first = torch.where(values.gather(dim, inside) == best, order.narrow(dim, 0, w), float(w))
    index = (run * w + first.amin(dim=dim, keepdim=True).long()).clamp_(max=n - 1)
    return index.squeeze(dim), best.squeeze(dim)


# entries per segment: along memory, long runs (one vectorised inner reduction each); across rows, short runs
# (the gather of a column's run touches a cache line per row): the fastest on 1024 x 1024, 2 cores
_SEGMENT, _STRIDED_SEGMENT = 64, 16


def _mutual_nearest_pairs(matrix: Tensor, largest: bool = False) -> tuple[Tensor, Tensor]:
    """Mutual nearest neighbours of a (..., N, M) matrix: (..., N) long, the mutual nearest column of each row
    or -1, and (..., N) the row's best value. Ties go to the lowest index: row i's first best column j is a
    match when i is column j's first best row."""
    cols, value = _first_best(matrix, dim=-1, largest=largest)
    if matrix.shape[-2] == 0 or matrix.shape[-1] == 0:
        return torch.full(matrix.shape[:-1], -1, dtype=torch.long, device=matrix.device), value
    rows, _ = _first_best(matrix, dim=-2, largest=largest)
    own = torch.arange(matrix.shape[-2], device=matrix.device)
    mutual = rows.gather(-1, cols) == own
    return torch.where(mutual, cols, -1), value


def mnn_of_distances(distance: Tensor, threshold: float = float("inf")) -> tuple[Tensor, Tensor]:
    """(..., N, M) distances -> (..., N) long, the column j that is row i's mutual nearest neighbour with distance
    < ``threshold`` or -1, and (..., N) the row's nearest distance. Ties go to the lowest index."""
    index, value = _mutual_nearest_pairs(distance)
    return torch.where(value < threshold, index, -1), value


def mnn_of_sparse_distances(rows: Tensor, cols: Tensor, distance: Tensor, n: int, m: int) -> tuple[Tensor, Tensor]:
    """Mutual nearest neighbours of a sparse (N, M) distance matrix, given as the entries (rows, cols, distance)
    (distance >= 0; every other entry is farther than all of these). The same answer as
    ``mnn_of_distances`` on the dense matrix for each pair whose distance is at most the largest radius
    within which the entries are complete: (N,) long, the mutual column or -1, and (N,) the row's best
    distance (inf for a row without entries).

    One ``scatter_reduce`` a side: for non-negative floats the bit pattern orders as the value, so
    ``bits << 32 | column`` takes the nearest column and, among equally near ones, the lowest."""
    none = torch.iinfo(torch.int64).max
    bits = distance.float().view(torch.int32).long() << 32
    row_best = torch.full((n,), none, dtype=torch.long, device=rows.device)
    row_best.scatter_reduce_(0, rows, bits | cols, "amin")
    col_best = torch.full((m,), none, dtype=torch.long, device=rows.device)
    col_best.scatter_reduce_(0, cols, bits | rows, "amin")
    found = row_best != none
    col = row_best & 0xFFFFFFFF
    row_of_col = col_best & 0xFFFFFFFF
    mutual = found & (row_of_col[col.clamp_(max=max(m - 1, 0))] == torch.arange(n, device=rows.device))
    value = torch.where(found, (row_best >> 32).int().view(torch.float32), float("inf"))
    return torch.where(mutual, col, -1), value


def match_mnn(desc0: Tensor, desc1: Tensor) -> Tensor:
    """(N, D), (M, D) unit descriptors -> (K, 2) index pairs (i, j) that are each other's best cosine match.

    Runs on the descriptors' device in float32 (no thresholds, as in the paper's evaluation)."""
    a, b = desc0.float(), desc1.float()
    with torch.no_grad():
        similarity = torch.mm(a, b.T, out=_similarity_buffer(a.shape[0], b.shape[0], a.device))
        index, _ = _mutual_nearest_pairs(similarity, largest=True)
    rows = torch.nonzero(index >= 0)[:, 0]
    return torch.stack([rows, index[rows]], dim=1)


_buffers = threading.local()


def _similarity_buffer(n: int, m: int, device: torch.device) -> Tensor | None:
    """On a CPU, one similarity matrix per thread, reused: PyTorch's CPU allocator has no cache, and a fresh
    4 MB matrix per pair is faulted in anew each time (~1 ms of a 1024 x 1024 match here). None elsewhere (the
    device's caching allocator reuses memory) and above 64 MB (not worth keeping for the rest of the process)."""
    if device.type != "cpu" or n * m > _KEPT_SIMILARITY:
        return None
    buffer = getattr(_buffers, "similarity", None)
    if buffer is None or buffer.numel() < n * m:
        buffer = _buffers.similarity = torch.empty(n * m)
    return buffer[:n * m].view(n, m)


_KEPT_SIMILARITY = 2**24  # float32 entries: 4096 x 4096 keypoints


def hamming_distance(desc0: np.ndarray, desc1: np.ndarray) -> Tensor:
    """(N, B), (M, B) packed uint8 binary descriptors (ORB) -> (N, M) float32 Hamming distances."""
    bits0 = torch.from_numpy(np.unpackbits(np.ascontiguousarray(desc0, dtype=np.uint8), axis=1)).float()
    bits1 = torch.from_numpy(np.unpackbits(np.ascontiguousarray(desc1, dtype=np.uint8), axis=1)).float()
    return bits0 @ (1 - bits1).T + (1 - bits0) @ bits1.T
