"""Validation cost per pair at 272x512 with 1024 keypoints: the planar metrics before (every pair on the CPU in
float64, ``reference_metrics``) and now (distance matrices, mutual nearest neighbours and inlier counts on the
model's device in float32; only the matches go to the CPU for OpenCV's RANSAC), the descriptor matching of a pair
alone, and the pose pair (matching + USAC-MAGSAC). Projects the time of one paper validation (2,000 frames, each
a planar pair and a real pair).

    python benchmarks/validation.py [--device cpu|cuda] [--pairs 20] [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).parent))

from _measure import measure, print_table
from hykey_lit.data import sample_homography
from hykey_lit.data.randomness import rng_for
from hykey_lit.geometry import in_image, mutual_nearest_matches, warp_points
from hykey_lit.metrics import THRESHOLDS, pair_pose_error, planar_pair_metrics
from hykey_lit.metrics.planar import _corner_errors
from hykey_lit.metrics.threads import map_on_cpu_threads
from reference_metrics import _descriptor_matches, planar_pair_metrics_float64


def planar_pair(seed: int, h: int, w: int, n: int, device: torch.device, noise_px: float = 0.5) -> tuple:
    """Two detections of a textured view pair: 60% of view 0's points seen again in view 1 with Gaussian
    localisation noise of ``noise_px`` per axis, the rest at random; descriptors alike for the re-seen points
    (noise 0.2), random otherwise. RANSAC's cost grows with the noise (fewer inliers at 1 px: more iterations)."""
    g = torch.Generator().manual_seed(seed)
    hom = torch.from_numpy(sample_homography(h, w, rng_for(seed, 0, 0, 1)))
    kp0 = torch.rand(n, 2, generator=g, dtype=torch.float64) * torch.tensor([w - 1.0, h - 1.0])
    kp1 = warp_points(kp0[None], hom[None])[0] + noise_px * torch.randn(n, 2, generator=g, dtype=torch.float64)
    fresh = torch.rand(n, generator=g) > 0.6
    kp1[fresh] = torch.rand(int(fresh.sum()), 2, generator=g, dtype=torch.float64) * torch.tensor([w - 1.0, h - 1.0])
    d0 = F.normalize(torch.randn(n, 128, generator=g), dim=1)
    d1 = F.normalize(d0 + 0.2 * torch.randn(n, 128, generator=g), dim=1)
    d1[fresh] = F.normalize(torch.randn(int(fresh.sum()), 128, generator=g), dim=1)
    return kp0.float().to(device), d0.to(device), kp1.float().to(device), d1.to(device), hom


def pose_pair(seed: int, h: int, w: int, n: int, device: torch.device) -> tuple:
    rng = np.random.default_rng(seed)
    k = np.array([[400.0, 0, w / 2], [0, 400, h / 2], [0, 0, 1]])
    a = np.radians(5)
    r = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    t = np.array([-0.1, 0.02, 0.01])
    world = rng.uniform([-0.6, -0.4, 2], [0.6, 0.4, 3], (n, 3))
    x0, x2 = world @ k.T, (world @ r.T + t) @ k.T
    kp0 = torch.from_numpy(x0[:, :2] / x0[:, 2:]).float().to(device)
    kp2 = torch.from_numpy(x2[:, :2] / x2[:, 2:] + rng.normal(0, 0.5, (n, 2))).float().to(device)
    g = torch.Generator().manual_seed(seed)
    d0 = F.normalize(torch.randn(n, 128, generator=g), dim=1).to(device)
    d2 = F.normalize(d0.cpu() + 0.3 * torch.randn(n, 128, generator=g), dim=1).to(device)
    return kp0, d0, kp2, d2, k, r, t


def pose_error(kp0: torch.Tensor, d0: torch.Tensor, kp2: torch.Tensor, d2: torch.Tensor, k: np.ndarray,
               r: np.ndarray, t: np.ndarray) -> float:
    m = mutual_nearest_matches(d0, d2).cpu().numpy()
    a, b = kp0.cpu().double().numpy()[m[:, 0]], kp2.cpu().double().numpy()[m[:, 1]]
    return pair_pose_error(a, b, k, k, r, t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--height", type=int, default=272)
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--top-k", type=int, default=1024)
    parser.add_argument("--pairs", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--frames", type=int, default=2000, help="frames of the projected validation")
    parser.add_argument("--noise", type=float, default=0.5, help="keypoint localisation noise (px per axis)")
    args = parser.parse_args()
    device = torch.device(args.device)
    h, w, n = args.height, args.width, args.top_k
    planar = [planar_pair(i, h, w, n, device, args.noise) for i in range(args.pairs)]
    poses = [pose_pair(i, h, w, n, device) for i in range(args.pairs)]
    size = (h, w)

    # the two implementations agree on these pairs (the test does this on real detections)
    for p in planar[:3]:
        new, old = planar_pair_metrics(*p, size), planar_pair_metrics_float64(*p, size, THRESHOLDS)
        assert all(np.allclose(new[k], old[k]) for k in ("rep", "ms", "mma", "mha")), "implementations disagree"

    def each(fn, pairs):  # noqa: ANN001, ANN202
        return lambda: [fn(*p) for p in pairs]

    rows = []
    before = measure(each(lambda *p: planar_pair_metrics_float64(*p, size, THRESHOLDS), planar), device,
                     args.repeats).seconds / args.pairs
    after = measure(each(lambda *p: planar_pair_metrics(*p, size), planar), device, args.repeats).seconds / args.pairs
    match = measure(each(lambda kp0, d0, kp1, d1, hom: mutual_nearest_matches(d0, d1), planar), device,
                    args.repeats).seconds / args.pairs
    match_before = measure(each(lambda kp0, d0, kp1, d1, hom: _descriptor_matches(d0.cpu(), d1.cpu()), planar),
                           device, args.repeats).seconds / args.pairs
    pose = measure(each(pose_error, poses), device, args.repeats).seconds / args.pairs
    pose_threads = measure(lambda: map_on_cpu_threads(lambda p: pose_error(*p), poses), device,
                           args.repeats).seconds / args.pairs
    ransac_inputs = []
    for kp0, d0, kp1, d1, hom in planar:  # the in-image matches, as planar_pair_metrics hands them to OpenCV
        m = mutual_nearest_matches(d0, d1).cpu()
        m0, m1 = kp0.cpu()[m[:, 0]], kp1.cpu()[m[:, 1]]
        inb = in_image(warp_points(m0[None].double(), hom[None])[0], h, w)
        ransac_inputs.append((m0[inb].numpy(), m1[inb].numpy(), np.zeros((4, 2)), h, w, {int(t) for t in THRESHOLDS}))
    ransac = measure(lambda: [_corner_errors(*r) for r in ransac_inputs], device, args.repeats).seconds / args.pairs
    rows.append(["planar pair, before (CPU float64)", f"{1000 * before:.2f}", "1.00x"])
    rows.append([f"planar pair, now ({device.type} float32 + CPU RANSAC)", f"{1000 * after:.2f}",
                 f"{before / after:.2f}x"])
    rows.append(["descriptor matching of a pair, before (arg-max both ways)", f"{1000 * match_before:.3f}", "1.00x"])
    rows.append([f"descriptor matching of a pair, now ({device.type})", f"{1000 * match:.3f}",
                 f"{match_before / match:.2f}x"])
    rows.append(["the five RANSAC homographies of MHA (CPU threads)", f"{1000 * ransac:.2f}", ""])
    rows.append(["pose pair (matching + MAGSAC + recoverPose), one after the other", f"{1000 * pose:.2f}", "1.00x"])
    rows.append(["pose pair, the pairs on CPU threads (as validation does)", f"{1000 * pose_threads:.2f}",
                 f"{pose / pose_threads:.2f}x"])
    print(f"device {device}, {n} keypoints, {h}x{w}, noise {args.noise} px, {args.pairs} pairs, "
          f"median of {args.repeats}, torch threads {torch.get_num_threads()}")
    print_table(["per pair", "ms", "speed-up"], rows)
    print(f"\nprojected metric time of one validation of {args.frames} frames (a planar and a real pair each): "
          f"before {args.frames * (before + pose) / 60:.1f} min, "
          f"now {args.frames * (after + pose_threads) / 60:.1f} min")


if __name__ == "__main__":
    main()
