"""Loss terms: each is zero or minimal where it should be, and the correspondences are right."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from hykey_lit.data import sample_homography, warp_points
from hykey_lit.data.pairs.randomness import rng_for
from hykey_lit.losses import (
    DescriptorLoss,
    DispersityPeakLoss,
    EpipolarLoss,
    EpipolarSchedule,
    KeypointSet,
    LossContext,
    ReliabilityLoss,
    ReprojectionLoss,
    local_nms,
    planar_correspondences,
)

H, W = 60, 80


def keypoint_set(points: torch.Tensor, descriptors: torch.Tensor, scores: torch.Tensor | None = None
                 ) -> KeypointSet:
    b, k = points.shape[:2]
    scores = torch.full((b, k), 0.8) if scores is None else scores
    return KeypointSet(points, scores, F.normalize(descriptors, dim=-1), torch.rand(b, k) * 0.5,
                       torch.ones(b, k, dtype=torch.bool), torch.ones(b, k, dtype=torch.bool))


def planar_setup(shuffle: bool = False, noise: float = 0.0) -> LossContext:
    g = torch.Generator().manual_seed(0)
    b, k = 2, 40
    hom = torch.stack([torch.from_numpy(sample_homography(H, W, rng_for(0, 0, i, 1))) for i in range(b)]).float()
    p0 = torch.rand(b, k, 2, generator=g) * torch.tensor([W * 0.6, H * 0.6]) + torch.tensor([W * 0.2, H * 0.2])
    p1 = warp_points(p0, hom) + noise * torch.randn(b, k, 2, generator=g)
    d = torch.randn(b, k, 16, generator=g)
    d1 = d[:, torch.randperm(k, generator=g)] if shuffle else d
    scores = torch.full((b, 1, H, W), 0.8)
    return LossContext(keypoint_set(p0, d), keypoint_set(p1, d1), scores, scores.clone(), hom)


def test_correspondences_of_exact_warps_are_the_identity_matching() -> None:
    ctx = planar_setup()
    inside = ctx.planar.inside0 & ctx.planar.inside1
    matches = ctx.planar.matches
    assert inside.sum() > 50
    for b in range(2):
        rows, cols = torch.nonzero(matches[b], as_tuple=True)
        assert torch.equal(rows, cols) and len(rows) == int((ctx.planar.inside0[b] & ctx.planar.inside1[b]).sum())


def test_perfect_correspondences_give_zero_reprojection_loss() -> None:
    assert ReprojectionLoss()(planar_setup()).item() < 1e-8
    assert ReprojectionLoss()(planar_setup(noise=1.0)).item() > 0.05


def test_identical_descriptors_beat_shuffled_ones() -> None:
    same, shuffled = DescriptorLoss()(planar_setup()), DescriptorLoss()(planar_setup(shuffle=True))
    assert same < 0.05 * shuffled


def test_reliability_rewards_consistent_descriptors() -> None:
    assert ReliabilityLoss()(planar_setup()) < ReliabilityLoss()(planar_setup(shuffle=True))


def test_peak_loss_weights_dispersity_by_confidence() -> None:
    ctx = planar_setup()
    low = DispersityPeakLoss()(ctx)
    ctx.keypoints0.dispersity = ctx.keypoints0.dispersity + 1.0
    assert DispersityPeakLoss()(ctx) > low
    # confident keypoints dominate: half at score 1 with dispersity 0.1, half at score 0 with dispersity 1.9
    kps = ctx.keypoints1
    half = kps.scores.shape[1] // 2
    kps.scores = torch.cat([torch.ones_like(kps.scores[:, :half]), torch.zeros_like(kps.scores[:, half:])], 1)
    kps.dispersity = torch.cat([torch.full_like(kps.scores[:, :half], 0.1),
                                torch.full_like(kps.scores[:, half:], 1.9)], 1)
    expected = (0.1 * torch.sigmoid(torch.tensor(9.0)) + 1.9 * torch.sigmoid(torch.tensor(-1.0))) / (
        torch.sigmoid(torch.tensor(9.0)) + torch.sigmoid(torch.tensor(-1.0)))
    assert torch.allclose(DispersityPeakLoss().view_loss(kps), expected) and expected < 0.6


def epipolar_setup(correct: bool) -> LossContext:
    rng = np.random.default_rng(0)
    k = torch.tensor([[70.0, 0, 40], [0, 70, 30], [0, 0, 1]])
    angle = 0.15
    r = torch.tensor([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]).float()
    t = torch.tensor([-0.3, 0.05, 0.02])
    n = 60
    world = torch.from_numpy(rng.uniform([-0.5, -0.4, 1.5], [0.5, 0.4, 2.5], (n, 3))).float()
    x0 = world @ k.T
    x2c = world @ r.T + t
    x2 = x2c @ k.T
    p0, p2 = (x0[:, :2] / x0[:, 2:])[None], (x2[:, :2] / x2[:, 2:])[None]
    d = torch.randn(1, n, 32)
    d2 = d if correct else d[:, torch.randperm(n)]
    scores = torch.full((1, 1, H, W), 0.8)
    base = keypoint_set(p0, d)
    ctx = LossContext(base, base, scores, scores, torch.eye(3)[None])
    ctx.epi_keypoints0, ctx.keypoints2 = keypoint_set(p0, d * 8), keypoint_set(p2, d2 * 8)
    ctx.K0, ctx.K2, ctx.R_02, ctx.t_02 = k[None], k[None], r[None], t[None]
    return ctx


def test_epipolar_loss_near_floor_for_true_matches_and_larger_for_wrong_ones() -> None:
    true_loss = EpipolarLoss()(epipolar_setup(True))
    wrong_loss = EpipolarLoss()(epipolar_setup(False))
    assert true_loss < 0.5 and wrong_loss > 10 * true_loss


def test_pure_rotation_gives_zero_sampson_error_on_true_points() -> None:
    ctx = epipolar_setup(True)
    ctx.t_02 = torch.tensor([[1e-3, 0.0, 0.0]])  # (almost) pure rotation: every correspondence is consistent
    assert EpipolarLoss()(ctx) < 1.0


def test_epipolar_gradient_reaches_descriptors_only() -> None:
    ctx = epipolar_setup(False)
    ctx.keypoints2.descriptors.requires_grad_(True)
    ctx.keypoints2.points.requires_grad_(True)
    EpipolarLoss()(ctx).backward()
    assert ctx.keypoints2.descriptors.grad.abs().sum() > 0 and ctx.keypoints2.points.grad is None


def test_local_nms_keeps_the_stronger_of_close_points() -> None:
    points = torch.tensor([[[10.0, 10.0], [11.0, 10.5], [30.0, 30.0]]])
    scores = torch.tensor([[0.5, 0.9, 0.2]])
    valid = local_nms(points, scores, torch.ones(1, 3, dtype=torch.bool))
    assert valid.tolist() == [[False, True, True]]


def test_schedule() -> None:
    s = EpipolarSchedule(0.25, warmup_epochs=5)
    assert s(0) == 0 and s(4.99) == 0 and s(5) == 0.25 and s(19) == 0.25
    ramp = EpipolarSchedule(0.25, warmup_epochs=2, ramp_epochs=2)
    assert ramp(1.9) == 0 and abs(ramp(3) - 0.125) < 1e-12 and ramp(10) == 0.25
    assert EpipolarSchedule(0.25, warmup_epochs=None)(100) == 0


def test_planar_correspondences_threshold() -> None:
    p0 = torch.tensor([[[20.0, 20.0], [40.0, 30.0]]])
    hom = torch.eye(3)[None]
    p1 = p0 + torch.tensor([[[3.0, 0.0], [6.0, 0.0]]])
    corr = planar_correspondences(p0, torch.ones(1, 2, dtype=torch.bool), p1, torch.ones(1, 2, dtype=torch.bool),
                                  hom, (H, W), threshold=5.0)
    assert corr.matches[0].tolist() == [[True, False], [False, False]]


def test_reliability_does_not_move_keypoints() -> None:
    """docs/protocol.md, Losses: the other view's score map is read at detached warped positions. Two keypoints, H a 5
    px
    shift in x, S0 constant 0.5, S1 a ramp in x: the gradient into the keypoint positions is exactly 0 (it was
    [[0.0046, 0], [-0.0029, 0]] when the positions were not detached)."""
    from hykey_lit.models import sample_map

    hom = torch.tensor([[1.0, 0.0, 5.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])[None]
    s0 = torch.full((1, 1, H, W), 0.5)
    s1 = torch.linspace(0.1, 0.9, W).view(1, 1, 1, W).expand(1, 1, H, W).clone()
    p0 = torch.tensor([[[20.0, 20.0], [40.0, 30.0]]], requires_grad=True)
    p1 = torch.tensor([[[25.5, 20.0], [44.0, 30.5]]], requires_grad=True)
    d0 = F.normalize(torch.tensor([[[1.0, 0.2], [0.3, 1.0]]]), dim=-1)
    d1 = F.normalize(torch.tensor([[[1.0, 0.9], [0.1, 1.0]]]), dim=-1)

    def kps(points: torch.Tensor, scores: torch.Tensor, desc: torch.Tensor) -> KeypointSet:
        ones = torch.ones(1, 2, dtype=torch.bool)
        return KeypointSet(points, sample_map(scores, points)[..., 0], desc, torch.zeros(1, 2), ones, ones)

    ctx = LossContext(kps(p0, s0, d0), kps(p1, s1, d1), s0, s1, hom)
    loss = ReliabilityLoss()(ctx)
    assert loss > 0
    loss.backward()
    assert torch.equal(p0.grad, torch.zeros_like(p0)) and torch.equal(p1.grad[..., 1], torch.zeros(1, 2))


def test_reliability_partner_is_the_nearest_point_in_the_other_view() -> None:
    """docs/protocol.md, Losses: nn01(i) is the k1 nearest to H k0_i measured in view 1. H = diag(2, 0.5), k0 = (20, 20)
    -> (40, 10); k1 = (43, 10) is 3 px away in view 1 and (40, 12.5) 2.5 px: the second is the partner, whose
    descriptor equals k0's, so L_rel = (0 + 1) / 3. The two-view mean distance picks the first: 2 / 3."""
    hom = torch.tensor([[2.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]])[None]
    scores = torch.full((1, 1, H, W), 0.8)
    p0 = torch.tensor([[[20.0, 20.0]]])
    p1 = torch.tensor([[[43.0, 10.0], [40.0, 12.5]]])
    e1, e2 = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 1.0])
    ctx = LossContext(keypoint_set(p0, e1.view(1, 1, 2)), keypoint_set(p1, torch.stack([e2, e1]).view(1, 2, 2)),
                      scores, scores.clone(), hom)
    assert ctx.planar.nn01.tolist() == [[1]] and ctx.planar.nn10.tolist() == [[0, 0]]
    assert ReliabilityLoss()(ctx).item() == pytest.approx(1 / 3, abs=1e-4)


def test_epipolar_keypoints_of_i0_are_not_suppressed_by_random_points() -> None:
    """docs/protocol.md, Losses runs DKD on I0 without random points for the epipolar term: a random point of higher
    score
    next to a detection suppresses it in the planar set, not in the epipolar one."""
    points = torch.tensor([[[10.0, 10.0], [30.0, 30.0], [11.0, 10.0]]])  # two detections, then one random point
    scores = torch.tensor([[0.5, 0.6, 0.9]])
    candidate = torch.ones(1, 3, dtype=torch.bool)
    valid = local_nms(points, scores, candidate)
    assert valid.tolist() == [[False, True, True]]
    kps = KeypointSet(points, scores, F.normalize(torch.randn(1, 3, 4), dim=-1), torch.zeros(1, 3),
                      torch.tensor([[True, True, False]]), valid, candidate=candidate)
    assert kps.only_detected().valid.tolist() == [[True, True]]


def test_training_keypoints_keep_the_detections_that_random_points_suppressed() -> None:
    from hykey_lit.losses import training_keypoints

    g = torch.Generator().manual_seed(3)
    scores = torch.rand(2, 1, 96, 128, generator=g)
    outputs = {"scores": scores, "descriptors": F.normalize(torch.randn(2, 8, 96, 128, generator=g), dim=1),
               "valid": torch.ones(2, 1, 96, 128, dtype=torch.bool)}
    kps = training_keypoints(outputs, 150, 150, generator=g)
    detections = kps.only_detected()
    planar_part = kps.valid[:, :150]
    assert detections.points.shape[1] == 150
    # among the detections alone, the NMS result is recomputed; it keeps every detection the planar set kept
    assert (detections.valid | ~planar_part).all()
    alone = local_nms(detections.points, detections.scores, kps.candidate[:, :150])
    assert torch.equal(detections.valid, alone) and int((detections.valid & ~planar_part).sum()) > 0
