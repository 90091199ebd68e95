"""Planar (synthetic homography) metrics: repeatability, matching score, MMA and MHA per threshold, their AUC
(docs/protocol.md, Metrics; docs/decisions.md: no diagonal hack in repeatability, AUC as trapezoid / threshold
span), the AUC of the mean corner error that HPatches evaluations report, and the localisation of the correct
matches (their reprojection error through the true homography, docs/metrics.md).

Everything up to the matched keypoints runs on the keypoints' device in float32; only the matches go to the
CPU, for OpenCV's RANSAC."""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Future

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor
from torchmetrics import Metric

from ..estimators import ransac_homography
from ..geometry import (
    in_image,
    invert_homography,
    match_mnn,
    mnn_of_distances,
    mnn_of_sparse_distances,
    warp_points,
)
from .auc import error_auc, threshold_auc
from .states import concatenated
from .threads import cpu_pool

THRESHOLDS = (1.0, 3.0, 5.0, 10.0, 20.0)
PLANAR_KEYS = ("rep", "ms", "mma", "mha")
# the AUC of the mean corner error of one RANSAC homography (3 px), at 1 / 3 / 5 px as in HPatches evaluations
CORNER_THRESHOLDS = (1.0, 3.0, 5.0)
CORNER_RANSAC_PX = 3
# localisation: the reprojection error of the correct matches (within LOC_PX of the true projection), per pair
# and pooled over pairs in a histogram of LOC_BIN_PX bins (its median and 90th percentile, exact to the bin)
LOC_PX = 3.0
LOC_BIN_PX = 0.01
LOC_BINS = round(LOC_PX / LOC_BIN_PX)


def localisation(offsets: Tensor) -> dict[str, np.ndarray]:
    """Localisation of one pair from the (M, 2) offsets detected minus true position (px) of its matches: over
    the correct ones (|offset| <= LOC_PX), the mean and median error, the mean offset (a bias of the detector's
    coordinates shows there, not in the spread) and the errors' histogram; NaN where no match is correct."""
    off = offsets.double().cpu()  # once: the errors and the mean offset read the same float64 copy
    err = off.norm(dim=1).numpy()
    correct = err <= LOC_PX
    hist = np.histogram(err[correct], bins=LOC_BINS, range=(0.0, LOC_PX))[0].astype(np.float64)
    if not correct.any():
        nan = np.array([np.nan])
        return {"loc": nan, "loc_median": nan, "loc_dx": nan, "loc_dy": nan, "loc_hist": hist}
    bias = off.numpy()[correct].mean(axis=0)
    return {"loc": np.array([err[correct].mean()]), "loc_median": np.array([np.median(err[correct])]),
            "loc_dx": bias[:1], "loc_dy": bias[1:], "loc_hist": hist}


def histogram_quantile(hist: np.ndarray, q: float, bin_width: float = LOC_BIN_PX) -> float:
    """The q-quantile of values counted in ``hist`` (bins of ``bin_width`` from 0), linear within its bin; NaN
    for an empty histogram."""
    total = hist.sum()
    if total <= 0:
        return float("nan")
    cumulative = np.cumsum(hist)
    k = int(np.searchsorted(cumulative, q * total))
    before = cumulative[k - 1] if k else 0.0
    return float(bin_width * (k + (q * total - before) / hist[k]))


def _pixel_distance(a: Tensor, b: Tensor) -> Tensor:
    # exact differences: cdist's matrix-product shortcut loses ~5e-3 px at 500 px coordinates in float32
    return torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist")


def repeated_distances(a: Tensor, a_warped: Tensor, b: Tensor, b_warped: Tensor, radius: float) -> Tensor:
    """The distances, at most ``radius``, of the mutual nearest pairs of two covisible keypoint sets under
    d_ij = (|a_i - H^-1 b_j| + |H a_i - b_j|) / 2 (``a_warped`` = H a, ``b_warped`` = H^-1 b), in any order.

    On a GPU from the dense (N, M) matrix. On a CPU from the pairs within reach only: with u, v the two
    distances, |(a_i, H a_i) - (H^-1 b_j, b_j)| = sqrt(u^2 + v^2) <= u + v = 2 d_ij, so a KD-tree (scipy) lists
    every pair with d_ij <= r in a 4-D ball of radius 2r (~10k of the 1M pairs at 1024 keypoints, r = 20 px).
    A row's nearest neighbour within r, ties included, is then among its listed pairs, so the mutual pairs
    within r are the dense matrix's; the distances are the same float32 operations (tested equal). Measured
    on 2 cores at 1024 keypoints: 2.1-3.3 ms against 4.2-7.6 ms for the dense matrix."""
    near = _repeated_dense if a.device.type != "cpu" else _repeated_sparse
    index, value = near(a, a_warped, b, b_warped, radius)
    return value[(index >= 0) & (value <= radius)]


def _repeated_dense(a: Tensor, a_warped: Tensor, b: Tensor, b_warped: Tensor, radius: float) -> tuple[Tensor, Tensor]:
    matrix = _pixel_distance(a, b_warped).add_(_pixel_distance(a_warped, b)).mul_(0.5)
    return mnn_of_distances(matrix)


def _repeated_sparse(a: Tensor, a_warped: Tensor, b: Tensor, b_warped: Tensor, radius: float) -> tuple[Tensor, Tensor]:
    p, q = torch.cat([a, a_warped], dim=1), torch.cat([b_warped, b], dim=1)
    reach = 2 * radius * (1 + 1e-4) + 1e-3  # float32 rounding of d against the tree's float64 distances
    pairs = cKDTree(p.numpy()).sparse_distance_matrix(cKDTree(q.numpy()), reach, output_type="ndarray")
    rows = torch.from_numpy(np.ascontiguousarray(pairs["i"], dtype=np.int64))
    cols = torch.from_numpy(np.ascontiguousarray(pairs["j"], dtype=np.int64))
    diff = p.index_select(0, rows) - q.index_select(0, cols)
    # the reduction of cdist's exact mode, bit for bit: cdist(x, y)[i, j] == (x[i] - y[j]).norm()
    d = diff[:, :2].norm(dim=1).add_(diff[:, 2:].norm(dim=1)).mul_(0.5)
    return mnn_of_sparse_distances(rows, cols, d, len(a), len(b))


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
        ``corner_error``: the mean corner error (px) of the homography estimated at 3 px, inf on failure;
        ``loc``, ``loc_median``, ``loc_dx``, ``loc_dy``, ``loc_hist``: the localisation of the correct matches
        (``localisation``).
    """
    return submit_planar_pair(kp0, desc0, kp1, desc1, h01, size, thresholds, matches).result()


class PendingPlanarPair:
    """A pair's planar metrics whose repeatability and RANSAC homographies may still be running on the CPU
    threads; ``result()`` waits for them and returns what ``planar_pair_metrics`` returns."""

    def __init__(self, out: dict[str, np.ndarray], thresholds: Sequence[float], repeated: Future[Tensor] | None,
                 covisible: float, estimates: dict[int, Future[np.ndarray | None]], corners: np.ndarray,
                 true_corners: np.ndarray) -> None:
        self._out, self._thresholds, self._repeated, self._covisible = out, thresholds, repeated, covisible
        self._estimates, self._corners, self._true = estimates, corners, true_corners

    def result(self) -> dict[str, np.ndarray]:
        out = self._out
        if self._repeated is not None:
            dist = self._repeated.result().cpu().double().numpy()
            out["rep"] = (dist[:, None] <= np.asarray(self._thresholds)).sum(0) / self._covisible
            self._repeated = None
        if not self._estimates:
            return out
        errors = {t: None if (est := f.result()) is None else np.linalg.norm(_apply(est, self._corners) - self._true,
                                                                               axis=1)
                  for t, f in self._estimates.items()}
        self._estimates = {}
        for k, t in enumerate(self._thresholds):
            cerr = errors[int(t)]
            if cerr is None or cerr.mean() > max(5 * t, 50):
                continue
            out["mha"][k] = (cerr <= t).mean()
        if errors[CORNER_RANSAC_PX] is not None:
            out["corner_error"] = np.array([errors[CORNER_RANSAC_PX].mean()])
        return out


def submit_planar_pair(kp0: Tensor, desc0: Tensor, kp1: Tensor, desc1: Tensor, h01: Tensor,
                       size: tuple[int, int], thresholds: Sequence[float] = THRESHOLDS,
                       matches: Tensor | None = None) -> PendingPlanarPair:
    """``planar_pair_metrics`` with MHA's RANSAC homographies (and, on a CPU, the repeatability) left running
    on the CPU threads; the rest is done when this returns. Scoring the next pair meanwhile keeps the cores
    (and a GPU) busy while OpenCV estimates: on 2 cores 1.1-1.3x more pairs a second than waiting for each at
    0.5 px localisation noise, 1.7-1.8x at 1 px (``benchmarks/validation.py``)."""
    h, w = size
    n_t = len(thresholds)
    out = {k: np.zeros(n_t) for k in PLANAR_KEYS}
    out["corner_error"] = np.array([np.inf])
    out.update(localisation(kp0.new_zeros(0, 2)))
    device = kp0.device
    kp0, kp1 = kp0.float(), kp1.float().to(device)
    h01 = h01.to(device, torch.float64)
    w01 = warp_points(kp0[None], h01[None])[0]
    w10 = warp_points(kp1[None], invert_homography(h01)[None])[0]
    cov0, cov1 = in_image(w01, h, w), in_image(w10, h, w)
    n0, n1 = int(cov0.sum()), int(cov1.sum())
    n_cov = 0.5 * (n0 + n1)
    taus = torch.tensor(thresholds, device=device, dtype=torch.float32)
    repeated: Future[Tensor] | None = None
    if n0 and n1:  # on a CPU thread (KD-tree and small ops: one core) while this one matches descriptors
        args = (kp0[cov0], w01[cov0], kp1[cov1], w10[cov1], max(thresholds))
        repeated = cpu_pool().submit(repeated_distances, *args) if device.type == "cpu" else _done(
            repeated_distances(*args))
    if matches is None:
        matches = match_mnn(desc0.to(device), desc1.to(device))
    matches = torch.as_tensor(matches, dtype=torch.long, device=device).reshape(-1, 2)
    out["matches"] = np.array([len(matches)])
    estimates: dict[int, Future[np.ndarray | None]] = {}
    if len(matches):
        m1 = kp1[matches[:, 1]]
        proj = w01[matches[:, 0]]
        inb = in_image(proj, h, w)
        err = (proj - m1).norm(dim=1)[inb]
        out.update(localisation((m1 - proj)[inb]))
        inliers = (err[:, None] <= taus).sum(0).cpu().double().numpy()
        out["ms"] = inliers / max(n_cov, 1)
        out["mma"] = inliers / len(matches)
        src, dst = kp0[matches[:, 0]][inb].cpu().numpy(), m1[inb].cpu().numpy()
        if len(src) >= 4:  # on the CPU threads; the caller goes on meanwhile
            whole_px = sorted({int(t) for t in thresholds} | {CORNER_RANSAC_PX})
            estimates = {t: cpu_pool().submit(ransac_homography, src, dst, t) for t in whole_px}
    corners = image_corners(h, w)
    return PendingPlanarPair(out, thresholds, repeated, n_cov, estimates, corners, _apply(h01.cpu().numpy(), corners))


def _done(value: Tensor) -> Future[Tensor]:
    future: Future[Tensor] = Future()
    future.set_result(value)
    return future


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
        # localisation: the sum of the per-pair mean errors and offsets over the pairs with correct matches,
        # and the pooled histogram of the correct matches' errors
        self.add_state("loc_sums", default=torch.zeros(3, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("loc_pairs", default=torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("loc_hist", default=torch.zeros(LOC_BINS, dtype=torch.float64), dist_reduce_fx="sum")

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
        if "loc_hist" in result:
            self.loc_hist += torch.as_tensor(result["loc_hist"], dtype=torch.float64, device=self.pairs.device)
            if np.isfinite(result["loc"][0]):
                self.loc_sums += torch.tensor([result[k][0] for k in ("loc", "loc_dx", "loc_dy")],
                                              dtype=torch.float64, device=self.pairs.device)
                self.loc_pairs += 1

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
        if self.loc_pairs > 0:  # no correct match in any pair: no localisation (absent, as pose without pairs)
            t = f"{LOC_PX:g}"
            for k, v in zip(("loc", "loc_dx", "loc_dy"), self.loc_sums / self.loc_pairs):
                out[f"{k}@{t}"] = v.to(torch.float64)
            hist = self.loc_hist.cpu().numpy()
            for name, q in (("loc_median", 0.5), ("loc_p90", 0.9)):
                out[f"{name}@{t}"] = torch.tensor(histogram_quantile(hist, q), dtype=torch.float64)
        out["pairs"] = self.pairs
        out["matches_per_pair"] = self.matches / n
        return out
