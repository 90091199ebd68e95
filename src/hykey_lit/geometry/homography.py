"""Homography warps of points and images (kornia) and the in-image test shared by losses and metrics."""

from __future__ import annotations

import torch
from kornia.geometry.linalg import transform_points
from kornia.geometry.transform import warp_perspective
from torch import Tensor


def warp_points(points: Tensor, homography: Tensor) -> Tensor:
    """(B, N, 2) pixels through (B, 3, 3) homographies (kornia's ``transform_points``), in the points' dtype."""
    return transform_points(homography.to(points.dtype), points)


def invert_homography(homography: Tensor) -> Tensor:
    """(..., 3, 3) inverse, computed in float64 and returned in the input's dtype (float32 inversion of a
    pixel-scale homography loses ~1e-4 px at the image corners)."""
    return torch.linalg.inv(homography.double()).to(homography.dtype)


def in_image(points: Tensor, height: int, width: int) -> Tensor:
    """(..., 2) pixels -> (...) bool: inside [0, W-1] x [0, H-1] (docs/protocol.md, Losses and Metrics)."""
    x, y = points[..., 0], points[..., 1]
    return (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)


def warp_images(images: Tensor, homographies: Tensor, inside: bool = True) -> tuple[Tensor, Tensor | None]:
    """Warp a batch by homographies: out(H x) = in(x), bilinear, zero outside.

    Args:
        images: (B, C, H, W).
        homographies: (B, 3, 3) source -> warped pixel maps.
        inside: also return the mask of pixels whose source lies inside the image (a second warp).

    Returns:
        warped (B, C, H, W) and inside (B, 1, H, W) bool (None when not asked for).
    """
    b, _, h, w = images.shape
    hom = homographies.to(images.dtype)
    warped = warp_perspective(images, hom, (h, w), mode="bilinear", padding_mode="zeros", align_corners=True)
    if not inside:
        return warped, None
    ones = torch.ones(b, 1, h, w, dtype=images.dtype, device=images.device)
    covered = warp_perspective(ones, hom, (h, w), mode="bilinear", padding_mode="zeros", align_corners=True)
    return warped, covered > 0.999
