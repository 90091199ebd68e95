"""The five HyKey loss terms (docs/protocol.md, Losses, with the fixes of docs/decisions.md), each batched over images
with masks.

Each term is a small module with a ``name`` that maps a ``LossContext`` to a scalar.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..geometry import sampson_distance
from ..models.dkd import sample_map
from .context import LossContext
from .keypoints import KeypointSet


def _confidence(scores: Tensor, threshold: float) -> Tensor:
    return torch.sigmoid(10 * (scores - threshold))


def huber(x: Tensor, delta: float) -> Tensor:
    """0.5 x^2 for |x| < delta, delta (|x| - delta / 2) beyond."""
    a = x.abs()
    return torch.where(a < delta, 0.5 * a * a, delta * (a - 0.5 * delta))


class DispersityPeakLoss(nn.Module):
    """L_pk: confidence-weighted mean dispersity of each view's detections (scores and dispersities of the
    same keypoints, docs/decisions.md), averaged over the two views of the planar pair."""

    name = "pk"

    def __init__(self, score_threshold: float = 0.1) -> None:
        super().__init__()
        self.score_threshold = score_threshold

    def view_loss(self, kps: KeypointSet) -> Tensor:
        use = (kps.valid & kps.detected).to(kps.scores.dtype)
        weight = _confidence(kps.scores, self.score_threshold) * use
        per_image = (weight * kps.dispersity).sum(1) / weight.sum(1).clamp_min(1e-8)
        return per_image.mean()

    def forward(self, ctx: LossContext) -> Tensor:
        return 0.5 * (self.view_loss(ctx.keypoints0) + self.view_loss(ctx.keypoints1))


class ReprojectionLoss(nn.Module):
    """L_rp: Huber of the symmetric L1 reprojection error of ground-truth matches, weighted by both
    keypoints' (detached) scores and confidences; per-image weighted mean, averaged over the batch."""

    name = "rp"

    def __init__(self, delta: float = 1.0, score_threshold: float = 0.1) -> None:
        super().__init__()
        self.delta, self.score_threshold = delta, score_threshold

    def forward(self, ctx: LossContext) -> Tensor:
        corr = ctx.planar
        s0, s1 = ctx.keypoints0.scores.detach(), ctx.keypoints1.scores.detach()
        w0 = s0 * _confidence(s0, self.score_threshold)
        w1 = s1 * _confidence(s1, self.score_threshold)
        weight = w0.unsqueeze(2) * w1.unsqueeze(1) * corr.matches
        error = huber(torch.where(corr.matches, corr.distance_l1, torch.zeros_like(corr.distance_l1)), self.delta)
        per_image = (weight * error).sum((1, 2)) / weight.sum((1, 2)).clamp_min(1e-12)
        return per_image.sum() / per_image.shape[0]


class ReliabilityLoss(nn.Module):
    """L_rel: a keypoint whose descriptor is unlike its nearest neighbour's in the other view should score
    low in both views; sparse, nearest-keypoint version of ALIKE's reliability loss (T = 0.1).

    The other view's score map is read at the warped positions with those positions detached (docs/protocol.md
    5.2): the term is about score confidence, and moving keypoints is the reprojection loss's job."""

    name = "rel"

    def __init__(self, temperature: float = 0.1) -> None:
        super().__init__()
        self.temperature = temperature

    def _direction(self, own: KeypointSet, other_scores: Tensor, warped: Tensor, inside: Tensor,
                   similarity: Tensor, nearest: Tensor) -> tuple[Tensor, Tensor]:
        a = sample_map(other_scores, warped.detach())[..., 0] * own.scores * inside
        best = similarity.gather(2, nearest.unsqueeze(2))[..., 0].detach()
        f = torch.exp((best - 1) / self.temperature)
        count = inside.sum(1).to(a.dtype)
        per_image = ((1 - f) * a).sum(1) * count / a.sum(1).clamp_min(1e-12)
        return per_image.sum(), count.sum()

    def forward(self, ctx: LossContext) -> Tensor:
        corr, sim = ctx.planar, ctx.similarity01
        l0, n0 = self._direction(ctx.keypoints0, ctx.scores1, corr.warped01, corr.inside0, sim, corr.nn01)
        l1, n1 = self._direction(ctx.keypoints1, ctx.scores0, corr.warped10, corr.inside1, sim.transpose(1, 2),
                                 corr.nn10)
        return (l0 + l1) / (n0 + n1).clamp_min(1)


class DescriptorLoss(nn.Module):
    """L_desc: symmetric cross-entropy of each ground-truth match over all candidate keypoints of the other
    view, on logits (cos - 1) / T (T = 0.1)."""

    name = "desc"

    def __init__(self, temperature: float = 0.1) -> None:
        super().__init__()
        self.temperature = temperature

    def forward(self, ctx: LossContext) -> Tensor:
        corr = ctx.planar
        logits = (ctx.similarity01 - 1) / self.temperature
        matches = corr.matches
        rows = F.log_softmax(logits.masked_fill(~corr.inside1.unsqueeze(1), float("-inf")), dim=2)
        cols = F.log_softmax(logits.masked_fill(~corr.inside0.unsqueeze(2), float("-inf")), dim=1)
        zero = torch.zeros_like(logits)
        total = -(torch.where(matches, rows, zero).sum() + torch.where(matches, cols, zero).sum())
        return total / (2 * matches.sum()).clamp_min(1)


class EpipolarLoss(nn.Module):
    """L_epi: expected Sampson error under soft descriptor correspondences, on a real second view.

    P = softmax(D0 D2^T / tau) over all candidate keypoints; per-pair pixel Sampson distance from the
    ground-truth fundamental matrix (kornia), capped at ``max_px`` and at its (detached) ``clip_quantile``;
    Huber(``huber_px``); per-anchor expected cost; the worst ``trim`` of anchors dropped; both directions.
    Keypoint positions are detached: the gradient reaches the descriptors only (docs/protocol.md, Losses).
    """

    name = "epi"

    def __init__(self, temperature: float = 0.1, huber_px: float = 5.0, max_px: float = 20.0,
                 clip_quantile: float = 0.9, trim: float = 0.1) -> None:
        super().__init__()
        self.temperature, self.huber_px, self.max_px = temperature, huber_px, max_px
        self.clip_quantile, self.trim = clip_quantile, trim

    def _direction(self, a: KeypointSet, b: KeypointSet, fundamental: Tensor) -> tuple[Tensor, Tensor]:
        bsz, na, nb = a.points.shape[0], a.points.shape[1], b.points.shape[1]
        pa = a.points.detach().float().unsqueeze(2).expand(bsz, na, nb, 2).reshape(bsz, -1, 2)
        pb = b.points.detach().float().unsqueeze(1).expand(bsz, na, nb, 2).reshape(bsz, -1, 2)
        d2 = sampson_distance(pa, pb, fundamental.float(), squared=True).view(bsz, na, nb)
        pair_ok = a.valid.unsqueeze(2) & b.valid.unsqueeze(1)
        r = torch.sqrt(d2 + 1e-12).clamp(max=self.max_px)
        with torch.no_grad():
            cap = torch.nanquantile(r.masked_fill(~pair_ok, float("nan")).flatten(1), self.clip_quantile, dim=1)
            cap = torch.nan_to_num(cap, nan=self.max_px)
        r = torch.minimum(r, cap.view(bsz, 1, 1))
        cost = huber(r, self.huber_px)
        logits = (a.descriptors.float() @ b.descriptors.float().transpose(1, 2)) / self.temperature
        p = torch.softmax(logits.masked_fill(~b.valid.unsqueeze(1), float("-inf")), dim=2)
        p = torch.nan_to_num(p, nan=0.0)  # anchors of an image with no valid partner
        anchor = (p * cost).sum(2)
        keep_count = torch.round((1 - self.trim) * a.valid.sum(1).float()).long()
        ranked = anchor.masked_fill(~a.valid, float("inf")).sort(dim=1).values
        keep = torch.arange(na, device=anchor.device).unsqueeze(0) < keep_count.unsqueeze(1)
        per_image = torch.where(keep, ranked, torch.zeros_like(ranked)).sum(1) / keep_count.clamp_min(1)
        return per_image, keep_count > 0

    def forward(self, ctx: LossContext) -> Tensor:
        if not ctx.has_epipolar:
            return ctx.scores0.new_zeros(())
        assert ctx.epi_keypoints0 is not None and ctx.keypoints2 is not None
        f02 = ctx.fundamental02
        l02, ok02 = self._direction(ctx.epi_keypoints0, ctx.keypoints2, f02)
        l20, ok20 = self._direction(ctx.keypoints2, ctx.epi_keypoints0, f02.transpose(1, 2))
        ok = ok02 & ok20
        return (0.5 * (l02 + l20) * ok).sum() / ok.sum().clamp_min(1)


LOSS_TERMS: dict[str, type[nn.Module]] = {
    cls.name: cls for cls in (DispersityPeakLoss, ReprojectionLoss, ReliabilityLoss, DescriptorLoss, EpipolarLoss)
}
PAPER_WEIGHTS = {"pk": 0.5, "rp": 1.0, "rel": 1.0, "desc": 5.0, "epi": 0.25}
