"""Metrics on hand-built cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from hykey_lit.metrics import (
    PlanarMetrics,
    PoseMetrics,
    mutual_nearest_matches,
    pair_pose_error,
    planar_pair_metrics,
    pose_auc,
    threshold_auc,
)

SIZE = (100, 120)


def grid_points(n: int = 8) -> torch.Tensor:
    ys, xs = torch.meshgrid(torch.linspace(10, 90, n), torch.linspace(10, 110, n), indexing="ij")
    return torch.stack([xs.flatten(), ys.flatten()], dim=1)


def test_identical_keypoints_under_identity_warp() -> None:
    kp = grid_points()
    desc = F.normalize(torch.randn(len(kp), 16), dim=1)
    out = planar_pair_metrics(kp, desc, kp.clone(), desc.clone(), torch.eye(3), SIZE)
    assert np.allclose(out["rep"], 1) and np.allclose(out["mma"], 1) and np.allclose(out["ms"], 1)
    assert np.allclose(out["mha"], 1)


def test_two_pixel_displacement_is_right_at_3px_and_wrong_at_1px() -> None:
    kp = grid_points()
    desc = F.normalize(torch.randn(len(kp), 16), dim=1)
    moved = kp + torch.tensor([2.0, 0.0])
    out = planar_pair_metrics(kp, desc, moved, desc, torch.eye(3), SIZE, thresholds=(1.0, 3.0))
    assert out["mma"].tolist() == [0.0, 1.0] and out["rep"].tolist() == [0.0, 1.0]


def test_wrong_descriptor_matches_lower_mma() -> None:
    kp = grid_points()
    desc = F.normalize(torch.randn(len(kp), 16), dim=1)
    out = planar_pair_metrics(kp, desc, kp, desc[torch.randperm(len(kp))], torch.eye(3), SIZE)
    assert out["mma"][1] < 0.2 and out["rep"][1] == 1.0


def test_mutual_nearest_matches() -> None:
    d0 = F.normalize(torch.tensor([[1.0, 0], [0, 1], [1, 1]]), dim=1)
    d1 = F.normalize(torch.tensor([[0.0, 1], [1, 0.1]]), dim=1)
    assert sorted(mutual_nearest_matches(d0, d1).tolist()) == [[0, 1], [1, 0]]


def test_auc_definitions() -> None:
    assert threshold_auc([1, 1, 1, 1, 1], [1, 3, 5, 10, 20]) == pytest.approx(100)
    assert threshold_auc([0, 1], [1, 3]) == pytest.approx(50)
    assert pose_auc([0.0] * 4, 10) == pytest.approx(100)
    assert pose_auc([180.0], 10) == 0


def noise_free_pair(seed: int = 0) -> tuple:
    rng = np.random.default_rng(seed)
    k = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    angle = np.radians(8)
    r = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    t = np.array([-0.2, 0.03, 0.05])
    world = rng.uniform([-1, -0.8, 3], [1, 0.8, 5], (150, 3))
    x0 = world @ k.T
    x2 = (world @ r.T + t) @ k.T
    return x0[:, :2] / x0[:, 2:], x2[:, :2] / x2[:, 2:], k, r, t


def test_ground_truth_pose_from_noise_free_matches() -> None:
    m0, m2, k, r, t = noise_free_pair()
    assert pair_pose_error(m0, m2, k, k, r, t) < 0.5


def test_failed_estimation_counts_as_a_failure() -> None:
    m0, m2, k, r, t = noise_free_pair()
    assert pair_pose_error(m0[:3], m2[:3], k, k, r, t) == 180.0
    metric = PoseMetrics()
    metric.update([0.1, 180.0, 7.0, 30.0])
    out = metric.compute()
    assert out["maa@5"] == 0.25 and out["maa@10"] == 0.5 and out["maa@20"] == 0.5 and out["failures"] == 1


def test_planar_metric_class_averages_pairs() -> None:
    kp = grid_points()
    desc = F.normalize(torch.randn(len(kp), 16), dim=1)
    metric = PlanarMetrics(thresholds=(1.0, 3.0))
    metric.update(kp, desc, kp, desc, torch.eye(3), SIZE)
    metric.update(kp, desc, kp + torch.tensor([2.0, 0.0]), desc, torch.eye(3), SIZE)
    out = metric.compute()
    assert float(out["mma@1"]) == 0.5 and float(out["mma@3"]) == 1.0 and float(out["pairs"]) == 2
    assert float(out["mma_auc"]) == pytest.approx(75.0)


def _ddp_metrics(rank: int, port: int, out: str) -> None:
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=2)
    planar, pose = PlanarMetrics(thresholds=(1.0, 3.0)), PoseMetrics()
    for pair in _pairs()[rank::2]:
        planar.update(*pair)
    pose.update([0.1, 180.0, 7.0, 30.0][rank::2])
    result = {**{f"planar/{k}": float(v) for k, v in planar.compute().items()},
              **{f"pose/{k}": float(v) for k, v in pose.compute().items()}}
    if rank == 0:
        torch.save(result, out)
    dist.destroy_process_group()


def _pairs() -> list[tuple]:
    g = torch.Generator().manual_seed(5)
    kp = grid_points()
    desc = F.normalize(torch.randn(len(kp), 16, generator=g), dim=1)
    shifts = [0.0, 2.0, 0.5, 4.0]
    return [(kp, desc, kp + torch.tensor([s, 0.0]), desc, torch.eye(3), SIZE) for s in shifts]


def test_metrics_agree_under_a_two_process_split(tmp_path) -> None:  # noqa: ANN001
    import socket

    import torch.multiprocessing as mp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = str(tmp_path / "ddp.pt")
    mp.spawn(_ddp_metrics, args=(port, out), nprocs=2, join=True)
    split = torch.load(out)
    planar, pose = PlanarMetrics(thresholds=(1.0, 3.0)), PoseMetrics()
    for pair in _pairs():
        planar.update(*pair)
    pose.update([0.1, 180.0, 7.0, 30.0])
    single = {**{f"planar/{k}": float(v) for k, v in planar.compute().items()},
              **{f"pose/{k}": float(v) for k, v in pose.compute().items()}}
    assert split.keys() == single.keys()
    for key in single:
        assert split[key] == pytest.approx(single[key]), key
    assert single["planar/pairs"] == 4 and single["pose/maa@10"] == 0.5
