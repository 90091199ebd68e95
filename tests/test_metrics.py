"""Metrics on hand-built cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from hykey_lit.geometry import mnn_of_distances, mnn_of_sparse_distances, warp_points
from hykey_lit.geometry.matching import _first_best, _mutual_nearest_pairs
from hykey_lit.metrics import (
    THRESHOLDS,
    PlanarMetrics,
    PoseMetrics,
    error_auc,
    match_mnn,
    pair_pose_error,
    planar_pair_metrics,
    pose_auc_1deg,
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


def test_match_mnn() -> None:
    d0 = F.normalize(torch.tensor([[1.0, 0], [0, 1], [1, 1]]), dim=1)
    d1 = F.normalize(torch.tensor([[0.0, 1], [1, 0.1]]), dim=1)
    assert sorted(match_mnn(d0, d1).tolist()) == [[0, 1], [1, 0]]


def _numpy_mutual_nearest(matrix: np.ndarray, largest: bool) -> np.ndarray:
    """The rule written plainly: row i's first best column j, column j's first best row; -1 where not mutual."""
    arg = np.argmax if largest else np.argmin
    best01, best10 = arg(matrix, axis=1), arg(matrix, axis=0)
    return np.where(best10[best01] == np.arange(len(matrix)), best01, -1)


@pytest.mark.parametrize("largest", [False, True])
@pytest.mark.parametrize(("n", "m"), [(1, 1), (7, 1), (1, 40), (600, 1024), (1100, 300), (300, 5000)])
def test_mutual_nearest_pairs_follow_the_first_best_rule(n: int, m: int, largest: bool) -> None:
    # small integers: many exact ties inside a row, inside a column, inside and across the 32-entry segments
    rng = np.random.default_rng(n + m)
    matrix = rng.integers(0, 6, (n, m)).astype(np.float32)
    matrix[rng.random((n, m)) < 0.01] = np.inf if not largest else -np.inf  # masked entries, as the losses have
    tensor = torch.from_numpy(matrix)
    index, value = _mutual_nearest_pairs(tensor, largest=largest)
    expected = _numpy_mutual_nearest(matrix, largest)
    assert (index.numpy() == expected).all()
    assert np.array_equal(value.numpy(), (matrix.max if largest else matrix.min)(axis=1))
    assert (expected >= 0).sum() > 0
    # batched: each matrix of a batch on its own
    batch = torch.stack([tensor, tensor.flip(0), tensor.flip(1)])
    index, _ = _mutual_nearest_pairs(batch, largest=largest)
    for got, single in zip(index, batch):
        assert (got.numpy() == _numpy_mutual_nearest(single.numpy(), largest)).all()


@pytest.mark.parametrize("shape", [(1,), (31,), (32,), (33,), (5, 97), (97, 5), (3, 64, 65), (2, 1, 7)])
def test_first_best_is_argmin_and_argmax_with_ties(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(len(shape) + shape[-1])
    values = torch.from_numpy(rng.integers(0, 3, shape).astype(np.float32))
    for dim in range(-len(shape), len(shape)):
        for largest in (False, True):
            index, best = _first_best(values, dim=dim, largest=largest)
            expected = values.argmax(dim) if largest else values.argmin(dim)
            assert torch.equal(index, expected), (dim, largest)
            assert torch.equal(best, values.gather(dim % values.dim(), expected.unsqueeze(dim)).squeeze(dim))


def test_mutual_nearest_within_equals_the_dense_rule_on_listed_entries() -> None:
    """Sparse entries, everything else farther: the mutual pairs among rows that have entries are the dense
    matrix's (with the unlisted entries at infinity), ties to the lowest index."""
    rng = np.random.default_rng(3)
    for case in range(40):
        n, m = rng.integers(1, 80, 2)
        matrix = rng.integers(0, 8, (n, m)).astype(np.float32)
        matrix[rng.random((n, m)) < rng.uniform(0.1, 0.9)] = np.inf
        dense = torch.from_numpy(matrix)
        rows, cols = torch.nonzero(torch.isfinite(dense), as_tuple=True)
        order = torch.randperm(len(rows), generator=torch.Generator().manual_seed(case))  # any order
        rows, cols = rows[order], cols[order]
        index, value = mnn_of_sparse_distances(rows, cols, dense[rows, cols], int(n), int(m))
        expected_index, expected_value = mnn_of_distances(dense)
        listed = torch.isfinite(expected_value)
        assert torch.equal(value, expected_value)
        assert torch.equal(index[listed], expected_index[listed]), case
        assert (index[~listed] == -1).all()


@pytest.mark.parametrize("seed", range(6))
def test_repeated_distances_from_the_kd_tree_equal_the_dense_matrix(seed: int) -> None:
    """The CPU's KD-tree pairs give the dense matrix's mutual pairs within the radius, distances bit for bit:
    random points, a grid (exact ties), duplicates, points seen once, and partners just inside and outside."""
    from hykey_lit.geometry import in_image, invert_homography
    from hykey_lit.metrics.planar import _repeated_dense, repeated_distances

    g = torch.Generator().manual_seed(seed)
    kp0 = torch.cat([torch.rand(500, 2, generator=g) * torch.tensor([511.0, 271.0]), grid_points(12) * 2.5])
    kp0 = torch.cat([kp0, kp0[:40]])
    hom = _homography().double() if seed % 2 else torch.eye(3, dtype=torch.float64)
    kp1 = warp_points(kp0[None].double(), hom[None])[0].float()
    kp1 = kp1 + (seed % 3 + 1) * torch.randn(kp1.shape, generator=g)
    kp1[:30] = kp1[:30] + torch.tensor([19.99, 0.0]) if seed < 3 else kp1[:30] + torch.tensor([20.01, 0.0])
    kp1 = kp1[torch.randperm(len(kp1), generator=g)]
    w01 = warp_points(kp0[None], hom[None])[0]
    w10 = warp_points(kp1[None], invert_homography(hom)[None])[0]
    c0, c1 = in_image(w01, 272, 512), in_image(w10, 272, 512)
    a, a_w, b, b_w = kp0[c0], w01[c0], kp1[c1], w10[c1]
    for radius in (1.0, 5.0, 20.0):
        sparse = repeated_distances(a, a_w, b, b_w, radius).sort().values
        index, value = _repeated_dense(a, a_w, b, b_w, radius)
        dense = value[(index >= 0) & (value <= radius)].sort().values
        assert torch.equal(sparse, dense), radius
        assert len(dense) >= 20


def test_auc_definitions() -> None:
    assert threshold_auc([1, 1, 1, 1, 1], [1, 3, 5, 10, 20]) == pytest.approx(1.0)
    assert threshold_auc([0, 1], [1, 3]) == pytest.approx(0.5)
    assert pose_auc_1deg([0.0] * 4, 10) == pytest.approx(1.0)
    assert pose_auc_1deg([180.0], 10) == 0 and error_auc([180.0], 10) == 0


def test_pose_aucs_on_hand_computed_cases() -> None:
    # errors all at 2 deg (n = 4), AUC@5. Literature: curve (0, 0) -> (2, 1/4), vertical to (2, 1), flat to 5:
    # (0.25 + 3) / 5. Reference: success 0, 0, 1, 1, 1, 1 at 0..5 deg: (0.5 + 3) / 5.
    assert error_auc([2.0] * 4, 5) == pytest.approx(0.65)
    assert pose_auc_1deg([2.0] * 4, 5) == pytest.approx(0.70)
    # uniform errors 1, 2, ..., 30 deg, AUC@10: the line k/30 up to 9 deg then flat (an error equal to tau is not
    # below it): (9 * 9/30 / 2 + 9/30) / 10; the reference samples the same line at 0..10: 10 * 10/30 / 2 / 10
    uniform = np.arange(1.0, 31.0)
    assert error_auc(uniform, 10) == pytest.approx(0.165)
    assert pose_auc_1deg(uniform, 10) == pytest.approx(1 / 6)
    # ties at 1 and 3 deg, AUC@5: (0, 0) -> (1, .25) | (1, .5) -> (3, .75) | (3, 1) -> (5, 1): .125 + 1.25 + 2
    assert error_auc([3.0, 1.0, 3.0, 1.0], 5) == pytest.approx(0.675)
    assert pose_auc_1deg([3.0, 1.0, 3.0, 1.0], 5) == pytest.approx(0.70)
    # an accurate method: the reference's AUC@5 is capped at 90%, the literature's is not
    assert pose_auc_1deg([0.1] * 10, 5) == pytest.approx(0.90)
    assert error_auc([0.1] * 10, 5) == pytest.approx((0.1 / 10 / 2 + 4.9) / 5)
    # failures (inf, 180) never count; no errors at all is no number
    assert error_auc([np.inf, 2.0], 5) == pytest.approx((0.5 + 1.5) / 5)
    assert np.isnan(error_auc([], 5)) and np.isnan(pose_auc_1deg([], 5))


def test_pose_metrics_report_both_aucs_and_no_numbers_without_pairs() -> None:
    metric = PoseMetrics()
    metric.update([2.0] * 4)
    out = metric.compute()
    assert float(out["auc_exact@5"]) == pytest.approx(0.65) and float(out["auc_1deg@5"]) == pytest.approx(0.70)
    assert "auc@5" not in out
    with pytest.warns(UserWarning, match="before the ``update``"):
        empty = PoseMetrics().compute()
    assert float(empty["pairs"]) == 0 and all(np.isnan(float(empty[k])) for k in ("maa@10", "auc_exact@10"))


def _homography() -> torch.Tensor:
    return torch.tensor([[0.95, -0.12, 24.0], [0.1, 1.05, -4.0], [2e-4, -1e-4, 1.0]])


def test_planar_metrics_under_a_real_homography() -> None:
    """Every other planar test used the identity: here H moves points, so warping with H^-1 instead of H, or
    scaling the thresholds, changes the answer."""
    hom = _homography()
    kp0 = grid_points(10)
    kp1 = warp_points(kp0[None].double(), hom[None].double())[0].float()
    desc = F.normalize(torch.randn(len(kp0), 16, generator=torch.Generator().manual_seed(1)), dim=1)
    inside = ((kp1[:, 0] >= 0) & (kp1[:, 0] <= SIZE[1] - 1) & (kp1[:, 1] >= 0) & (kp1[:, 1] <= SIZE[0] - 1))
    assert 40 < int(inside.sum()) < len(kp0)  # some points leave the image: covisibility matters
    kp1, desc1 = kp1[inside], desc[inside]
    out = planar_pair_metrics(kp0, desc, kp1, desc1, hom, SIZE)
    assert np.allclose(out["rep"], 1) and np.allclose(out["ms"], 1) and np.allclose(out["mma"], 1)
    assert np.allclose(out["mha"], 1) and out["corner_error"][0] < 0.05
    # 4 px off in view 1: wrong at 1 and 3 px, right at 5 px and beyond (a threshold scaled by 1.5 says 3 px)
    moved = planar_pair_metrics(kp0, desc, kp1 + torch.tensor([4.0, 0.0]), desc1, hom, SIZE)
    assert (moved["mma"] > 0).tolist() == [False, False, True, True, True]
    assert (moved["rep"] > 0).tolist() == [False, False, True, True, True]
    inverse = planar_pair_metrics(kp0, desc, warp_points(kp0[None], torch.linalg.inv(hom)[None])[0], desc, hom,
                                  SIZE)
    assert inverse["mma"][1] < 0.1  # the partner under H^-1 is not a correct match under H


def test_corner_error_auc() -> None:
    hom = _homography()
    kp0 = grid_points(10)
    kp1 = warp_points(kp0[None].double(), hom[None].double())[0].float()
    desc = F.normalize(torch.randn(len(kp0), 16, generator=torch.Generator().manual_seed(1)), dim=1)
    metric = PlanarMetrics()
    metric.update(kp0, desc, kp1, desc, hom, SIZE)  # exact: corner error ~0
    metric.update(kp0, desc, kp1[torch.randperm(len(kp1), generator=torch.Generator().manual_seed(2))], desc, hom,
                  SIZE)  # scrambled points: no homography near the truth
    out = metric.compute()
    # one pair at ~0 px and one far off: the literature AUC of [~0, large] is ~50% at every threshold
    for t in (1, 3, 5):
        assert float(out[f"h_auc@{t}"]) == pytest.approx(0.50, abs=0.02)


def test_planar_metric_compute_follows_every_update_and_reset() -> None:
    """update_pair, compute, update_pair, compute: the second compute sees both pairs (no stale cache)."""
    import warnings

    kp = grid_points()
    desc = F.normalize(torch.randn(len(kp), 16), dim=1)
    good = planar_pair_metrics(kp, desc, kp, desc, torch.eye(3), SIZE)
    bad = planar_pair_metrics(kp, desc, kp + torch.tensor([30.0, 0.0]), desc, torch.eye(3), SIZE)
    metric = PlanarMetrics()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # torchmetrics warns "compute called before update" on the bypass
        metric.update_pair(good)
        assert float(metric.compute()["mma@3"]) == 1.0
        metric.update_pair(bad)
        assert float(metric.compute()["mma@3"]) == 0.5 and float(metric.compute()["pairs"]) == 2
        metric.reset()
        metric.update_pair(bad)
        assert float(metric.compute()["mma@3"]) == 0.0 and float(metric.compute()["pairs"]) == 1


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
    assert float(out["mma_auc"]) == pytest.approx(0.75)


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


def test_device_metrics_equal_the_former_float64_ones_on_real_detections(tiny_data: dict, tmp_path) -> None:  # noqa: ANN001
    """The float32 on-device metrics give the numbers of the former float64 CPU code (``benchmarks/
    reference_metrics.py``) on SIFT detections of the tiny test split, pair by pair."""
    import sys
    from pathlib import Path

    from hykey_lit.evaluation import ClassicalDetector, EvalConfig, export_predictions

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from reference_metrics import planar_pair_metrics_float64

    root = str(Path(tiny_data["robotic"]).parent)
    detector = ClassicalDetector("sift", 300)
    records = export_predictions(detector, EvalConfig(data=root, split="test", step=3, top_k=300), tmp_path,
                                 progress=False)
    assert len(records) >= 8
    compared = 0
    for rec in records:
        p0, p1 = rec["pred"][0], rec["pred"][1]
        args = (torch.from_numpy(p0["keypoints"]), torch.from_numpy(p0["descriptors"]),
                torch.from_numpy(p1["keypoints"]), torch.from_numpy(p1["descriptors"]), torch.from_numpy(rec["H_01"]),
                rec["size"])
        new, old = planar_pair_metrics(*args), planar_pair_metrics_float64(*args, THRESHOLDS)
        for key in ("rep", "ms", "mma", "mha", "matches"):
            assert np.allclose(new[key], old[key], rtol=0, atol=1e-12), key
        compared += int(new["matches"][0] > 0)
    assert compared >= 8


@pytest.mark.parametrize("seed", range(4))
def test_repeatability_equals_the_former_float64_code_with_ties(seed: int) -> None:
    """Repeatability (float32, the KD-tree's pairs on a CPU) gives the former float64 code's numbers on dense
    points with duplicates and a grid (exact ties), under the identity and a real H, with points seen once (far
    partners)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from reference_metrics import planar_pair_metrics_float64

    g = torch.Generator().manual_seed(seed)
    size = (272, 512)
    kp0 = torch.cat([torch.rand(300, 2, generator=g) * torch.tensor([511.0, 271.0]), grid_points(12) * 2.5])
    kp0 = torch.cat([kp0, kp0[:50]])  # duplicates: equal distances to every point
    hom = _homography() if seed % 2 else torch.eye(3)
    kp1 = warp_points(kp0[None].double(), hom[None].double())[0].float()
    kp1 = kp1 + 3.0 * torch.randn(kp1.shape, generator=g) * (torch.rand(len(kp1), 1, generator=g) < 0.7)
    fresh = torch.rand(len(kp1), generator=g) < 0.4  # seen once: their nearest points lie 5-30 px away
    kp1[fresh] = torch.rand(int(fresh.sum()), 2, generator=g) * torch.tensor([511.0, 271.0])
    desc = F.normalize(torch.randn(len(kp0), 8, generator=g), dim=1)
    new = planar_pair_metrics(kp0, desc, kp1, desc, hom, size)
    old = planar_pair_metrics_float64(kp0, desc, kp1, desc, hom, size, THRESHOLDS)
    assert np.allclose(new["rep"], old["rep"], rtol=0, atol=1e-12)
    assert 0.05 < new["rep"][0] < new["rep"][-1] <= 1


def test_magsac_gets_float32_points_as_in_the_reference() -> None:
    """estimate_relative_pose hands OpenCV float32 normalised points (the reference's keypoints and K are
    float32): given float64 inputs it returns what OpenCV returns for the float32 points, pair by pair."""
    import cv2

    from hykey_lit.metrics import estimate_relative_pose

    k = np.array([[400.0, 0, 128.3], [0, 401.0, 96.7], [0, 0, 1]])
    a = np.radians(6)
    r = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    t = np.array([-0.4, 0.05, 0.02])
    errors = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        world = rng.uniform([-0.6, -0.4, 2], [0.6, 0.4, 3], (300, 3))
        x0, x2 = world @ k.T, (world @ r.T + t) @ k.T
        m0 = x0[:, :2] / x0[:, 2:]
        m2 = x2[:, :2] / x2[:, 2:] + rng.normal(0, 0.5, (300, 2))
        m2[:60] = rng.uniform(0, 256, (60, 2))  # outliers
        ours = estimate_relative_pose(m0, m2, k, k)
        k32 = k.astype(np.float32)
        n0 = (m0.astype(np.float32) - k32[:2, 2]) / k32[[0, 1], [0, 1]]
        n2 = (m2.astype(np.float32) - k32[:2, 2]) / k32[[0, 1], [0, 1]]
        thresh = float(1.0 / np.mean([k32[0, 0], k32[1, 1], k32[0, 0], k32[1, 1]]))
        e, mask = cv2.findEssentialMat(n0, n2, np.eye(3), method=cv2.USAC_MAGSAC, prob=0.99999, threshold=thresh)
        best = max((cv2.recoverPose(c, n0, n2, np.eye(3), 1e9, mask=mask.copy()) for c in np.split(e, len(e) // 3)),
                   key=lambda res: res[0])
        assert ours is not None
        np.testing.assert_array_equal(ours[0], best[1])
        np.testing.assert_array_equal(ours[1], best[2][:, 0])
        errors.append(pair_pose_error(m0, m2, k, k, r, t))
    assert np.median(errors) < 5.0, errors


def test_pose_errors_on_cpu_threads_equal_the_sequential_ones() -> None:
    """Validation and evaluate hand the pose pairs to a pool of threads: USAC-MAGSAC seeds its generator per call,
    so any thread, in any order, gives the sequential results (the design relies on it)."""
    from hykey_lit.metrics.threads import cpu_pool

    k = np.array([[300.0, 0, 128.0], [0, 300.0, 96.0], [0, 0, 1]])
    jobs = []
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        a = np.radians(rng.uniform(2, 10))
        r = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        t = np.array([-0.3, rng.uniform(-0.1, 0.1), 0.02])
        world = rng.uniform([-0.6, -0.4, 2], [0.6, 0.4, 3], (200, 3))
        x0, x2 = world @ k.T, (world @ r.T + t) @ k.T
        m0 = (x0[:, :2] / x0[:, 2:]).astype(np.float32)
        m2 = (x2[:, :2] / x2[:, 2:] + rng.normal(0, 1.0, (200, 2))).astype(np.float32)
        m2[:50] = rng.uniform(0, 256, (50, 2))
        jobs.append((m0, m2, k, k, r, t))
    sequential = [pair_pose_error(*job) for job in jobs]
    assert list(cpu_pool().map(lambda job: pair_pose_error(*job), jobs)) == sequential
    reversed_order = [f.result() for f in [cpu_pool().submit(pair_pose_error, *job) for job in reversed(jobs)]]
    assert reversed_order[::-1] == sequential
    assert len(set(sequential)) == len(sequential)  # twelve different pairs, not one answer


def test_submitted_planar_pairs_resolved_in_any_order_equal_the_waited_ones() -> None:
    """``submit_planar_pair`` leaves the repeatability and MHA's RANSAC to CPU threads; resolving many pending
    pairs late, in reverse order, gives what ``planar_pair_metrics`` gives pair by pair."""
    from hykey_lit.metrics import submit_planar_pair

    hom = _homography()
    size = (272, 512)
    pairs = []
    for seed in range(6):
        g = torch.Generator().manual_seed(seed)
        kp0 = torch.rand(400, 2, generator=g) * torch.tensor([511.0, 271.0])
        kp1 = warp_points(kp0[None].double(), hom[None].double())[0].float()
        kp1 = kp1 + (0.5 + seed) * torch.randn(kp1.shape, generator=g)
        desc0 = F.normalize(torch.randn(400, 32, generator=g), dim=1)
        desc1 = F.normalize(desc0 + 0.3 * torch.randn(400, 32, generator=g), dim=1)
        pairs.append((kp0, desc0, kp1, desc1, hom, size))
    waited = [planar_pair_metrics(*pair) for pair in pairs]
    pending = [submit_planar_pair(*pair) for pair in pairs]
    late = [p.result() for p in reversed(pending)][::-1]
    for a, b in zip(waited, late):
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(a[key], b[key]), key
    assert all(w["mha"][-1] > 0 and w["rep"][-1] > 0.5 for w in waited)
    assert len({float(w["mma"][0]) for w in waited}) > 3  # the pairs differ


def test_localisation_of_correct_matches_against_a_hand_computation() -> None:
    """Known offsets of view-1 keypoints from their true projections under a real homography: the metric is the
    mean, median and mean vector of the offsets of the matches within 3 px (numpy, float64), the far ones left
    out; the pooled median and 90th percentile of two pairs from the histogram, within its 0.01 px bins."""
    from hykey_lit.metrics.planar import LOC_PX

    hom = _homography()
    kp0 = grid_points(10)
    true1 = warp_points(kp0[None].double(), hom[None].double())[0]
    rng = np.random.default_rng(4)
    offsets = rng.uniform(-1.5, 1.5, size=(len(kp0), 2)) + np.array([0.3, -0.2])  # a bias of (0.3, -0.2)
    offsets[::7] = [8.0, 0.0]  # wrong matches (also at half the offset): not localisation
    kp1 = (true1 + torch.from_numpy(offsets)).float()
    inside = ((true1[:, 0] >= 0) & (true1[:, 0] <= SIZE[1] - 1) & (true1[:, 1] >= 0) &
              (true1[:, 1] <= SIZE[0] - 1)).numpy()
    desc = F.normalize(torch.randn(len(kp0), 16, generator=torch.Generator().manual_seed(2)), dim=1)
    keep = torch.from_numpy(inside)
    matches = torch.stack([torch.arange(len(kp0))[keep], torch.arange(int(keep.sum()))], dim=1)
    out = planar_pair_metrics(kp0, desc, kp1[keep], desc[keep], hom, SIZE, matches=matches)
    # the offsets as float32 positions give them, in float64
    realised = (kp1.double() - true1).numpy()[inside]
    err = np.linalg.norm(realised, axis=1)
    correct = err <= LOC_PX
    assert (~correct).sum() > 0 and correct.sum() > 40
    assert out["loc"][0] == pytest.approx(err[correct].mean(), abs=1e-5)
    assert out["loc_median"][0] == pytest.approx(np.median(err[correct]), abs=1e-5)
    assert [out["loc_dx"][0], out["loc_dy"][0]] == pytest.approx(realised[correct].mean(axis=0), abs=1e-5)
    assert out["loc_hist"].sum() == correct.sum()

    metrics = PlanarMetrics(THRESHOLDS)
    metrics.update_pair(out)
    half = planar_pair_metrics(kp0, desc, (true1 + 0.5 * torch.from_numpy(offsets)).float()[keep], desc[keep],
                               hom, SIZE, matches=matches)
    metrics.update_pair(half)
    values = metrics.compute()
    realised_half = np.linalg.norm(((true1 + 0.5 * torch.from_numpy(offsets)).float().double() - true1).numpy()
                                   [inside], axis=1)
    pooled = np.concatenate([err[correct], realised_half[realised_half <= LOC_PX]])
    assert float(values["loc@3"]) == pytest.approx(0.5 * (out["loc"][0] + half["loc"][0]))
    ordered = np.sort(pooled)
    for key, q in (("loc_median@3", 0.5), ("loc_p90@3", 0.9)):  # between the order statistics around q n, to a bin
        k = q * len(ordered)
        low, high = ordered[max(int(np.ceil(k)) - 1, 0)], ordered[min(int(np.ceil(k)), len(ordered) - 1)]
        assert low - 0.01 <= float(values[key]) <= high + 0.01, key
    # no correct match: no localisation (NaN), and the pair does not enter the mean
    far = planar_pair_metrics(kp0, desc, (true1 + 10.0).float()[keep], desc[keep], hom, SIZE, matches=matches)
    assert np.isnan(far["loc"][0]) and far["loc_hist"].sum() == 0
    metrics.update_pair(far)
    assert float(metrics.compute()["loc@3"]) == pytest.approx(float(values["loc@3"]))
    alone = PlanarMetrics(THRESHOLDS)
    alone.update_pair(far)
    assert not any(k.startswith("loc") for k in alone.compute())  # no correct match anywhere: no number
