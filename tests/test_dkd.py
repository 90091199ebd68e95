"""Batched DKD: agreement with kornia's ALIKED DKD, gradients, borders."""

from __future__ import annotations

import torch
from kornia.feature.aliked.aliked import DKD

from hykey_lit.models import detect_keypoints, simple_nms


def peak_map(batch: int, h: int, w: int, peaks: int, seed: int) -> torch.Tensor:
    """Isolated Gaussian blobs of distinct heights on a zero background, >= 6 px from every edge, so that
    SuperPoint's simple NMS and kornia's strict-maximum NMS keep the same pixels and no border rule bites."""
    g = torch.Generator().manual_seed(seed)
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                            indexing="ij")
    maps = torch.zeros(batch, 1, h, w)
    for b in range(batch):
        centres: list[tuple[float, float]] = []
        while len(centres) < peaks:
            cx = 6 + torch.rand(1, generator=g).item() * (w - 13)
            cy = 6 + torch.rand(1, generator=g).item() * (h - 13)
            if all((cx - x) ** 2 + (cy - y) ** 2 > 64 for x, y in centres):
                centres.append((cx, cy))
        for i, (cx, cy) in enumerate(centres):
            height = 0.3 + 0.6 * (i + 1) / peaks
            blob = height * torch.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / (2 * 0.8**2))
            maps[b, 0] = torch.maximum(maps[b, 0], blob * (blob > 1e-3))
    return maps


def test_matches_kornia_dkd() -> None:
    b, h, w, k = 3, 60, 90, 20
    scores = peak_map(b, h, w, k, seed=0)
    ours = detect_keypoints(scores, top_k=k)
    kps, kscores, kdisp = DKD(radius=2, top_k=k)(scores)
    scale = torch.tensor([w - 1, h - 1], dtype=torch.float32)
    for i in range(b):
        theirs = (kps[i] + 1) / 2 * scale
        assert ours.valid[i].all() and len(theirs) == k
        dist = torch.cdist(ours.keypoints[i].double(), theirs.double())
        nearest = dist.min(dim=1)
        assert nearest.values.max() < 1e-4
        assert nearest.indices.unique().numel() == k  # one-to-one
        assert torch.allclose(ours.scores[i], kscores[i][nearest.indices], atol=1e-5)
        assert torch.allclose(ours.dispersity[i], kdisp[i][nearest.indices], atol=1e-5)


def test_gradients_reach_the_score_map() -> None:
    scores = (peak_map(2, 40, 50, 8, seed=1) + 0.05 * torch.rand(2, 1, 40, 50)).requires_grad_(True)
    found = detect_keypoints(scores, top_k=8)
    (found.keypoints.sum() + found.scores.sum() + found.dispersity.sum()).backward()
    assert scores.grad is not None and scores.grad.abs().sum() > 0
    # only the pixels in selected windows get gradient from positions and dispersities; scores sample
    # bilinearly near the keypoints, so the gradient stays local
    assert (scores.grad != 0).float().mean() < 0.2


def test_positions_gradient_points_towards_mass() -> None:
    scores = torch.zeros(1, 1, 20, 20)
    scores[0, 0, 10, 10] = 1.0
    scores[0, 0, 10, 11] = 0.9
    scores.requires_grad_(True)
    found = detect_keypoints(scores, top_k=1)
    x = found.keypoints[0, 0, 0]
    assert 10.0 < x.item() < 11.0  # soft-argmax pulled toward the right neighbour
    x.backward()
    assert scores.grad[0, 0, 10, 11] > 0 and scores.grad[0, 0, 10, 9] < 0


def test_border_is_alike_style() -> None:
    h, w = 20, 24
    scores = torch.zeros(1, 1, h, w)
    scores[0, 0, 2, 10] = 0.9  # row 2 < r + 1: removed at the top
    scores[0, 0, h - 3, 10] = 0.8  # row h - 3 kept at the bottom (only r = 2 rows removed there)
    scores[0, 0, 10, w - 2] = 0.7  # column w - 2 removed
    found = detect_keypoints(scores, top_k=5)
    kept = found.keypoints[0][found.valid[0]].round()
    assert kept.tolist() == [[10.0, h - 3.0]]


def test_simple_nms_keeps_isolated_maxima() -> None:
    scores = torch.zeros(1, 1, 11, 11)
    scores[0, 0, 5, 5], scores[0, 0, 5, 6], scores[0, 0, 1, 1] = 1.0, 0.5, 0.7
    kept = simple_nms(scores, radius=2)
    assert kept[0, 0, 5, 5] == 1.0 and kept[0, 0, 5, 6] == 0 and kept[0, 0, 1, 1] == 0.7


def test_top_k_larger_than_map() -> None:
    found = detect_keypoints(torch.rand(2, 1, 8, 8), top_k=1000)
    assert found.keypoints.shape == (2, 64, 2)


def test_max_filter_equals_max_pool() -> None:
    from hykey_lit.models.dkd import max_filter

    x = torch.rand(2, 1, 17, 23)
    for radius in (1, 2, 3):
        expected = torch.nn.functional.max_pool2d(x, 2 * radius + 1, stride=1, padding=radius)
        assert torch.equal(max_filter(x, radius), expected)
