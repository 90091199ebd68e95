"""Keypoint sets used by the losses: DKD detections plus random points, as fixed-size batched tensors with
validity masks (no ragged per-image lists, so every loss runs batched)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from ..models.dkd import detect_keypoints, sample_descriptors, sample_map


@dataclass
class KeypointSet:
    """K points for each of B images.

    Attributes:
        points: (B, K, 2) pixels (x, y); detected ones carry gradient through the soft-argmax.
        scores: (B, K) score map at the points (with gradient).
        descriptors: (B, K, D) unit descriptors (with gradient).
        dispersity: (B, K) DKD dispersity (0 for random points).
        detected: (B, K) bool: a DKD detection (False: a random point).
        valid: (B, K) bool: usable (a real peak or random point on a valid pixel, kept by the local NMS).
        candidate: (B, K) bool: ``valid`` before the local NMS (None: not kept), so that a subset can be
            suppressed again among itself (``only_detected``).
    """

    points: Tensor
    scores: Tensor
    descriptors: Tensor
    dispersity: Tensor
    detected: Tensor
    valid: Tensor
    candidate: Tensor | None = None

    def _map(self, fn: Callable[[Tensor], Tensor]) -> KeypointSet:
        return KeypointSet(*(None if (v := getattr(self, f)) is None else fn(v) for f in self.__dataclass_fields__))

    def index(self, rows: Tensor) -> KeypointSet:
        return self._map(lambda v: v[rows])

    def only_detected(self, nms_radius: float = 2.0) -> KeypointSet:
        """The detected part (the first block of points) with the local NMS run among the detections alone, as
        DKD without random points would give (docs/protocol.md, Losses: the epipolar term's keypoints of I0): a random
        point never suppresses a detection here."""
        k = int(self.detected[0].sum()) if self.detected.numel() else 0
        part = self._map(lambda v: v[:, :k])
        if part.candidate is not None:
            part.valid = local_nms(part.points, part.scores, part.candidate, nms_radius)
        return part


def _valid_at(valid: Tensor, points: Tensor) -> Tensor:
    """(B, 1, H, W) bool mask at the rounded (B, K, 2) points (False outside)."""
    b, _, h, w = valid.shape
    xy = points.detach().round().long()
    inside = (xy[..., 0] >= 0) & (xy[..., 0] < w) & (xy[..., 1] >= 0) & (xy[..., 1] < h)
    flat = (xy[..., 1].clamp(0, h - 1) * w + xy[..., 0].clamp(0, w - 1))
    return inside & valid.view(b, -1).gather(1, flat)


def local_nms(points: Tensor, scores: Tensor, valid: Tensor, radius: float = 2.0) -> Tensor:
    """Suppress points with a stronger valid neighbour closer than ``radius`` px (ties: the lower index wins).

    Batched replacement for the reference's anchor-based loop (docs/protocol.md, Keypoint detection (DKD));
    returns the new valid mask.
    """
    k = points.shape[1]
    d = torch.cdist(points.detach().float(), points.detach().float())
    s = scores.detach()
    order = torch.arange(k, device=points.device)
    stronger = (s.unsqueeze(1) > s.unsqueeze(2)) | ((s.unsqueeze(1) == s.unsqueeze(2))
                                                     & (order.view(1, 1, k) < order.view(1, k, 1)))
    suppressor = (d < radius) & stronger & valid.unsqueeze(1) & ~torch.eye(k, dtype=torch.bool, device=points.device)
    return valid & ~suppressor.any(dim=2)


def training_keypoints(outputs: dict[str, Tensor], top_k: int, random_points: int, radius: int = 2,
                       temperature: float = 0.1, generator: torch.Generator | None = None,
                       nms_radius: float = 2.0) -> KeypointSet:
    """Detections (top-k DKD) and ``random_points`` uniform random points per image (docs/protocol.md, Keypoint
    detection (DKD), training).

    Unlike the reference, points on invalid pixels are dropped even if that drops all of them, and random
    points on invalid pixels too (their descriptors are zero vectors).
    """
    scores, descriptors, valid_map = outputs["scores"], outputs["descriptors"], outputs["valid"]
    b, _, h, w = scores.shape
    found = detect_keypoints(scores, top_k, radius, temperature)
    points, dispersity, detected = found.keypoints, found.dispersity, torch.ones_like(found.valid)
    valid = found.valid & _valid_at(valid_map, points)
    if random_points > 0:
        scale = torch.tensor([w - 1, h - 1], device=scores.device, dtype=points.dtype)
        rand = torch.rand(b, random_points, 2, device=scores.device, generator=generator).to(points.dtype) * scale
        points = torch.cat([points, rand], dim=1)
        dispersity = torch.cat([dispersity, dispersity.new_zeros(b, random_points)], dim=1)
        detected = torch.cat([detected, detected.new_zeros(b, random_points)], dim=1)
        valid = torch.cat([valid, _valid_at(valid_map, rand)], dim=1)
    point_scores = sample_map(scores, points)[..., 0]
    kept = local_nms(points, point_scores, valid, nms_radius)
    return KeypointSet(points, point_scores, sample_descriptors(descriptors, points), dispersity, detected, kept,
                       candidate=valid)
