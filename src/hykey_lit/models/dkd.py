"""Differentiable keypoint detection (ALIKE/ALIKED style), batched over images (docs/protocol.md, Keypoint detection
(DKD)).

Written here rather than taken from kornia because kornia's ``DKD`` loops over images in Python, unfolds the
whole score map into (H * W) x 25 patches although only top-k windows are used, and uses a different NMS and
border. This module gathers only the k windows it needs, for every image of the batch at once.

Intended differences to ``kornia.feature.aliked.aliked.DKD`` (the tests compare the two where these agree):
- NMS is SuperPoint's ``simple_nms`` (max-pool, two suppression rounds) as in the reference, not kornia's
  strict local maxima: on plateaus of equal scores the two keep different pixels.
- The border follows ALIKE: 3 px (r + 1) at the top and left, 2 px (r) at the bottom and right; kornia
  removes r on every side.
- Top-k always returns k points per image (a fixed-size batch), with ``valid`` False for points that are not
  a positive NMS peak; ``HyKeyNet.detect`` drops those, so no zero-score point reaches evaluation.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from .kernels import SparseDescriptors


@dataclass
class DetectedKeypoints:
    """Batched DKD output: K keypoints for each of B images.

    Attributes:
        keypoints: (B, K, 2) positions in pixels, (x, y) = (column, row).
        scores: (B, K) score map bilinearly sampled at the keypoints (with gradient).
        dispersity: (B, K) soft-argmax dispersity in [0, 2] (with gradient).
        valid: (B, K) bool, True where the point is a positive NMS peak.
    """

    keypoints: Tensor
    scores: Tensor
    dispersity: Tensor
    valid: Tensor


def max_filter(x: Tensor, radius: int) -> Tensor:
    """Max over each (2r+1)^2 window (outside = -inf), as F.max_pool2d(x, 2r+1, 1, r) but separable and
    built from shifted maxima: about 8x faster on the CPU, where max_pool2d also computes indices."""
    out = x
    for dim in (-1, -2):
        pad = [0, 0, 0, 0]
        pad[0 if dim == -1 else 2] = pad[1 if dim == -1 else 3] = radius
        padded = F.pad(out, pad, value=float("-inf"))
        n = out.shape[dim]
        out = padded.narrow(dim, 0, n)
        for shift in range(1, 2 * radius + 1):
            out = torch.maximum(out, padded.narrow(dim, shift, n))
    return out


def simple_nms(scores: Tensor, radius: int, iterations: int = 2) -> Tensor:
    """SuperPoint-style NMS: keep local maxima in a (2r+1)^2 window, then recover maxima hidden by them.

    Args:
        scores: (B, 1, H, W) score map (no gradient needed).

    Returns:
        (B, 1, H, W) scores where kept, 0 elsewhere.
    """
    max_pool = functools.partial(max_filter, radius=radius)
    zeros = torch.zeros_like(scores)
    keep = scores == max_pool(scores)
    for _ in range(iterations):
        suppressed = max_pool(keep.to(scores.dtype)) > 0
        remaining = torch.where(suppressed, zeros, scores)
        keep = keep | ((remaining == max_pool(remaining)) & ~suppressed)
    return torch.where(keep, scores, zeros)


def pixels_to_grid(points: Tensor, height: int, width: int) -> Tensor:
    """(..., 2) pixel (x, y) -> normalised [-1, 1] with the align-corners convention (docs/protocol.md)."""
    # from tensors, not Python floats, so that an exported graph keeps the size dynamic; in float64 then cast, the
    # same float32 scale as 2.0 / (width - 1) in Python
    spans = [points.new_full((), torch.sym_max(n - 1, 1), dtype=torch.float64) for n in (width, height)]
    scale = (2.0 / torch.stack(spans)).to(points.dtype)
    return points * scale - 1.0


def sample_map(feature_map: Tensor, points: Tensor) -> Tensor:
    """Bilinearly sample (align_corners=True) a map at pixel positions.

    Args:
        feature_map: (B, C, H, W).
        points: (B, N, 2) pixel (x, y).

    Returns:
        (B, N, C).
    """
    if feature_map.dim() != 4 or points.dim() != 3 or points.shape[-1] != 2:
        raise ValueError(f"sample_map expects (B, C, H, W) and (B, N, 2); got {tuple(feature_map.shape)}, "
                         f"{tuple(points.shape)}")
    h, w = feature_map.shape[-2:]
    grid = pixels_to_grid(points.to(torch.promote_types(points.dtype, torch.float32)), h, w)
    out = F.grid_sample(feature_map, grid.unsqueeze(1).to(feature_map.dtype), mode="bilinear",
                        align_corners=True)
    return out[:, :, 0].transpose(1, 2)


def sample_descriptors(descriptor_map: Tensor | SparseDescriptors, points: Tensor) -> Tensor:
    """(B, D, H, W) descriptors (a dense map, or a field that computes only the sampled pixels) sampled at
    (B, N, 2) pixels, L2-normalised: (B, N, D)."""
    if not isinstance(descriptor_map, Tensor):  # a sparse field (models/kernels.py)
        return descriptor_map.sample(points)
    return F.normalize(sample_map(descriptor_map, points), dim=-1, eps=1e-12)


def zero_border(scores: Tensor, radius: int) -> Tensor:
    """Zero r + 1 rows/columns at the top/left and r at the bottom/right (ALIKE's border, docs/protocol.md, Keypoint
    detection (DKD))."""
    h, w = scores.shape[-2:]
    rows = torch.arange(h, device=scores.device).view(h, 1)
    cols = torch.arange(w, device=scores.device).view(1, w)
    inside = (rows > radius) & (rows < h - radius) & (cols > radius) & (cols < w - radius)
    return scores * inside


def _window_offsets(radius: int, device: torch.device, dtype: torch.dtype) -> Tensor:
    """(K^2, 2) offsets (dx, dy), row-major over the window (dy outer, dx inner)."""
    r = torch.arange(-radius, radius + 1, device=device, dtype=dtype)
    dy, dx = torch.meshgrid(r, r, indexing="ij")
    return torch.stack([dx.reshape(-1), dy.reshape(-1)], dim=-1)


SUBPIXEL = ("soft-argmax", "quadratic")


def quadratic_offsets(scores: Tensor, row: Tensor, col: Tensor) -> Tensor:
    """(B, K, 2) sub-pixel offsets (dx, dy) of the peaks at (``row``, ``col``) (B, K): per axis, the vertex of the
    parabola through the log scores one pixel either side (exact for a Gaussian peak, as SIFT's and SuperPoint's
    descendants refine theirs), clamped to [-0.5, 0.5]; 0 where the three values are not a maximum.

    Written here: kornia's sub-pixel refiners (``ConvQuadInterp3d``, ``ConvSoftArgmax2d``) work on dense maps and
    scale space, not on the k peaks DKD keeps."""
    b, _, h, w = scores.shape
    logs = torch.log(scores[:, 0].clamp_min(1e-12).to(torch.promote_types(scores.dtype, torch.float32)))
    flat = logs.flatten(1)

    def at(dr: int, dc: int) -> Tensor:
        r = (row + dr).clamp(0, h - 1)
        c = (col + dc).clamp(0, w - 1)
        return flat.gather(1, r * w + c)

    centre = at(0, 0)
    out = []
    for before, after in ((at(0, -1), at(0, 1)), (at(-1, 0), at(1, 0))):
        curvature = before - 2 * centre + after
        step = 0.5 * (before - after) / torch.where(curvature < 0, curvature, torch.full_like(curvature, -1.0))
        out.append(torch.where(curvature < 0, step, torch.zeros_like(step)).clamp(-0.5, 0.5))
    return torch.stack(out, dim=-1)


def detect_keypoints(
    scores: Tensor,
    top_k: int,
    radius: int = 2,
    temperature: float = 0.1,
    score_threshold: float = 0.0,
    subpixel: str = "soft-argmax",
) -> DetectedKeypoints:
    """Detect top-k keypoints with sub-pixel refinement, batched.

    Args:
        scores: (B, 1, H, W) score map in [0, 1] (masked already). Gradients flow from the returned positions,
            scores and dispersities back into it.
        top_k: keypoints per image (clipped to H * W).
        radius: NMS and soft-argmax radius (window 2r + 1).
        temperature: soft-argmax temperature.
        score_threshold: an NMS peak must score above this to be ``valid``.
        subpixel: ``"soft-argmax"`` (DKD's, the paper's; what training uses) or ``"quadratic"`` (the log-score
            parabola's vertex, ``quadratic_offsets``: a test-time refinement; the dispersity stays the
            soft-argmax's).
    """
    if subpixel not in SUBPIXEL:
        raise ValueError(f"subpixel must be one of {SUBPIXEL}, got {subpixel!r}")
    if scores.dim() != 4 or scores.shape[1] != 1:
        raise ValueError(f"detect_keypoints expects a (B, 1, H, W) score map, got {tuple(scores.shape)}")
    if top_k < 1:
        raise ValueError(f"top_k must be >= 1, got {top_k}")
    b, _, h, w = scores.shape
    k = min(top_k, h * w)
    with torch.no_grad():
        peaks = zero_border(simple_nms(scores.detach(), radius), radius)
        peak_values, flat_index = peaks.flatten(1).topk(k, dim=1)
    valid = peak_values > score_threshold

    # Gather only the k windows needed: one flat index per (keypoint, window offset) into the padded map.
    side = 2 * radius + 1
    padded = F.pad(scores[:, 0], (radius, radius, radius, radius))
    wp = w + 2 * radius
    # the width as a tensor: tensor-by-tensor integer division exports to ONNX with a dynamic width (a symbolic
    # Python int in ``%`` does not), and is exact either way
    width = flat_index.new_full((), w)
    row = torch.div(flat_index, width, rounding_mode="floor")
    col = flat_index - row * width
    window = torch.arange(side, device=scores.device)
    window_index = (window.view(side, 1) * wp + window.view(1, side)).view(1, 1, -1)
    gather_index = (row * wp + col).unsqueeze(-1) + window_index  # (B, K, side^2)
    patches = padded.flatten(1).gather(1, gather_index.flatten(1)).view(b, k, side * side)

    coord_dtype = torch.promote_types(scores.dtype, torch.float32)
    patches = patches.to(coord_dtype)
    offsets = _window_offsets(radius, scores.device, coord_dtype)
    weights = torch.exp((patches - patches.max(dim=-1, keepdim=True).values.detach()) / temperature)
    weights = weights / weights.sum(dim=-1, keepdim=True)
    residual = weights @ offsets  # (B, K, 2)
    spread = ((offsets.view(1, 1, -1, 2) - residual.unsqueeze(2)) / radius).pow(2).sum(-1)
    dispersity = (weights * spread).sum(-1)
    keypoints = torch.stack([col, row], dim=-1).to(coord_dtype) + residual
    if subpixel == "quadratic":
        keypoints = torch.stack([col, row], dim=-1).to(coord_dtype) + quadratic_offsets(scores, row, col)
    keypoint_scores = sample_map(scores, keypoints)[..., 0]
    return DetectedKeypoints(keypoints, keypoint_scores, dispersity, valid)
