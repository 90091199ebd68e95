"""The learned keypoint refinement's loss (``models/refinement.py``): the residual of the refined detections under
the ground truth, trained on detached inputs so that it moves the refinement's weights alone (docs/decisions.md,
"A learned keypoint refinement").

- Planar pair (I0, I1 = H I0): the symmetric reprojection error ||H r0 - r1|| and ||H^-1 r1 - r0|| (px) of the
  refined detections r of the ground-truth matches whose detections lie within ``max_px`` (the localisation
  metric's 3 px: nearer than that a match is the same point placed imprecisely; farther, another peak).
- Real pair (I0, I2, with pose): the Sampson distance (px) of the refined detections of the mutual nearest
  descriptor matches whose detections lie within ``max_px`` of each other's epipolar line, as Kim et al. train on
  posed images.

Each part is the mean over its matches, the loss their sum (a part without matches adds 0).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from ..geometry import invert_homography, match_mnn, sampson_distance, warp_points
from .context import LossContext
from .keypoints import KeypointSet

Refine = Callable[[dict[str, Tensor], Tensor], Tensor]


def _norm(x: Tensor) -> Tensor:
    return torch.sqrt(x.pow(2).sum(-1) + 1e-12)  # differentiable at 0


def detected_block(kps: KeypointSet) -> int:
    """The detections come first in a keypoint set (``training_keypoints``); random points after them."""
    return int(kps.detected[0].sum()) if kps.detected.numel() else 0


def refined_detections(refine: Refine, outputs: dict[str, Tensor], kps: KeypointSet, jitter_px: float = 0.0,
                       generator: torch.Generator | None = None) -> Tensor:
    """(B, k, 2) the refined detections, from detached maps and positions: the gradient reaches the refinement only.
    ``jitter_px``: each start first moved by a uniform offset of up to that per axis (drawn from ``generator``), so
    that the refinement learns where a point belongs from anywhere near it, not only from where DKD put it."""
    k = detected_block(kps)
    maps = {"input": outputs["input"].detach(), "scores": outputs["scores"].detach()}
    start = kps.points[:, :k].detach()
    if jitter_px > 0:
        noise = torch.rand(start.shape, generator=generator, dtype=torch.float64).to(start)
        start = start + (2 * noise - 1) * jitter_px
    return refine(maps, start)


def planar_refinement_loss(ctx: LossContext, refined0: Tensor, refined1: Tensor, max_px: float = 3.0) -> Tensor:
    k0, k1 = refined0.shape[1], refined1.shape[1]
    corr = ctx.planar
    valid = ctx.keypoints0.valid[:, :k0].unsqueeze(2) & ctx.keypoints1.valid[:, :k1].unsqueeze(1)
    near = corr.matches[:, :k0, :k1] & (corr.distance[:, :k0, :k1] < max_px) & valid
    b, i, j = near.nonzero(as_tuple=True)
    if b.numel() == 0:
        return refined0.sum() * 0.0
    h01 = ctx.h01.to(refined0.dtype)[b]
    r0, r1 = refined0[b, i].unsqueeze(1), refined1[b, j].unsqueeze(1)
    e1 = _norm(warp_points(r0, h01) - r1)
    e0 = _norm(warp_points(r1, invert_homography(h01)) - r0)
    return 0.5 * (e0.mean() + e1.mean())


def epipolar_refinement_loss(ctx: LossContext, refined0: Tensor, refined2: Tensor, max_px: float = 3.0) -> Tensor:
    """``refined0``: the refined detections of the I0 views with a partner (``ctx.epi_keypoints0``'s rows)."""
    assert ctx.epi_keypoints0 is not None and ctx.keypoints2 is not None
    fundamental = ctx.fundamental02.to(refined0.dtype)
    k0, k2 = refined0.shape[1], refined2.shape[1]
    a, c = ctx.epi_keypoints0, ctx.keypoints2
    losses = []
    for n in range(refined0.shape[0]):
        use0, use2 = a.valid[n, :k0], c.valid[n, :k2]
        pairs = match_mnn(a.descriptors[n, :k0][use0].detach(), c.descriptors[n, :k2][use2].detach())
        if not len(pairs):
            continue
        i0, i2 = use0.nonzero()[pairs[:, 0], 0], use2.nonzero()[pairs[:, 1], 0]  # the pairs' indices in the sets
        p0, p2 = refined0[n, i0].unsqueeze(0), refined2[n, i2].unsqueeze(0)
        with torch.no_grad():
            before = sampson_distance(a.points[n, i0].unsqueeze(0).to(p0.dtype),
                                      c.points[n, i2].unsqueeze(0).to(p0.dtype), fundamental[n : n + 1])[0]
        keep = before < max_px
        if keep.any():
            d2 = sampson_distance(p0[:, keep], p2[:, keep], fundamental[n : n + 1], squared=True)[0]
            losses.append(torch.sqrt(d2 + 1e-12).mean())
    if not losses:
        return refined0.sum() * 0.0
    return torch.stack(losses).mean()
