"""Ground-truth correspondences between two keypoint sets under a homography (docs/protocol.md, Losses), batched."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..geometry import in_image, invert_homography, mnn_of_distances, warp_points

__all__ = ["PlanarCorrespondences", "in_image", "mutual_nearest", "planar_correspondences"]


def mutual_nearest(distance: Tensor, threshold: float = float("inf")) -> Tensor:
    """(B, N, M) distances -> (B, N, M) bool: the mutual nearest pairs below ``threshold`` (``mnn_of_distances``
    as the mask the losses weigh with)."""
    index, _ = mnn_of_distances(distance, threshold)
    out = torch.zeros_like(distance, dtype=torch.bool)
    if out.numel():
        out.scatter_(2, index.clamp_min(0).unsqueeze(2), (index >= 0).unsqueeze(2))
    return out


@dataclass
class PlanarCorrespondences:
    """For B pairs of K0 and K1 points.

    Attributes:
        warped01: (B, K0, 2) points of view 0 mapped into view 1 (with gradient).
        warped10: (B, K1, 2) points of view 1 mapped into view 0.
        inside0, inside1: (B, K0), (B, K1) valid points whose warp lands in the other image.
        distance: (B, K0, K1) symmetric L2 reprojection distance, inf where either point is not ``inside``.
        distance_l1: (B, K0, K1) the L1 analogue (with gradient), for the reprojection loss.
        matches: (B, K0, K1) bool mutual nearest neighbours with distance < threshold.
        nn01: (B, K0) index of the inside point of view 1 nearest to each warped point of view 0, measured in
            view 1 (docs/protocol.md, Losses: ||k1_j - H k0_i||), for the reliability loss.
        nn10: (B, K1) the inside point of view 0 nearest to each H^-1 k1_j, measured in view 0.
    """

    warped01: Tensor
    warped10: Tensor
    inside0: Tensor
    inside1: Tensor
    distance: Tensor
    distance_l1: Tensor
    matches: Tensor
    nn01: Tensor
    nn10: Tensor


def planar_correspondences(points0: Tensor, valid0: Tensor, points1: Tensor, valid1: Tensor, h01: Tensor,
                           size: tuple[int, int], threshold: float = 5.0) -> PlanarCorrespondences:
    """Correspondences of two keypoint sets under H_01 (pixel x of view 0 -> H x in view 1).

    Args:
        points0, points1: (B, K0, 2), (B, K1, 2) pixels.
        valid0, valid1: (B, K0), (B, K1) bool.
        h01: (B, 3, 3).
        size: (H, W) of both images.
        threshold: ground-truth match distance in px (paper: 5).
    """
    h, w = size
    warped01 = warp_points(points0, h01)
    warped10 = warp_points(points1, invert_homography(h01))
    inside0 = valid0 & in_image(warped01, h, w)
    inside1 = valid1 & in_image(warped10, h, w)
    diff0 = points0.unsqueeze(2) - warped10.unsqueeze(1)  # (B, K0, K1, 2) in view 0
    diff1 = warped01.unsqueeze(2) - points1.unsqueeze(1)  # in view 1
    pair_ok = inside0.unsqueeze(2) & inside1.unsqueeze(1)
    distance_l1 = 0.5 * (diff0.abs().sum(-1) + diff1.abs().sum(-1))
    with torch.no_grad():
        dist0, dist1 = diff0.norm(dim=-1), diff1.norm(dim=-1)
        distance = (0.5 * (dist0 + dist1)).masked_fill(~pair_ok, float("inf"))
        matches = mutual_nearest(distance, threshold) & pair_ok
        # the reliability loss's partner is the nearest point in one view, not in the two-view mean
        nn01 = _argmin_or_zero(dist1.masked_fill(~pair_ok, float("inf")), 2, valid0)
        nn10 = _argmin_or_zero(dist0.masked_fill(~pair_ok, float("inf")), 1, valid1)
    return PlanarCorrespondences(warped01, warped10, inside0, inside1, distance, distance_l1, matches, nn01, nn10)


def _argmin_or_zero(distance: Tensor, dim: int, like: Tensor) -> Tensor:
    if distance.shape[dim] == 0:
        return torch.zeros_like(like, dtype=torch.long)
    return distance.argmin(dim=dim)
