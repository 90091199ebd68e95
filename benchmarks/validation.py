"""Validation cost per pair at 272x512 with 1024 keypoints: the planar metrics before (every pair on the CPU in
float64, ``reference_metrics``) and now (distance matrices, mutual nearest neighbours and inlier counts on the
model's device in float32; only the matches go to the CPU for OpenCV's RANSAC), the descriptor matching of a pair
alone, and the pose pair (matching + USAC-MAGSAC). Projects the time of one paper validation (2,000 frames, each
a planar pair and a real pair). Each round runs every measurement once, so a speed-up is the median of
ratios taken seconds apart (the range beside it): this shared VM's speed drifts more than that between runs.

    python benchmarks/validation.py [--device cpu|cuda] [--pairs 20] [--repeats 7]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from statistics import median

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).parent))

from _measure import measure_rounds, print_table
from hykey_lit.data import sample_homography
from hykey_lit.data.pairs.randomness import rng_for
from hykey_lit.estimators import ransac_homography
from hykey_lit.geometry import in_image, invert_homography, match_mnn, warp_points
from hykey_lit.metrics import THRESHOLDS, pair_pose_error, planar_pair_metrics, submit_planar_pair
from hykey_lit.metrics.planar import _repeated_dense, repeated_distances
from hykey_lit.metrics.threads import cpu_pool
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
    m = match_mnn(d0, d2).cpu().numpy()
    a, b = kp0.cpu().double().numpy()[m[:, 0]], kp2.cpu().double().numpy()[m[:, 1]]
    return pair_pose_error(a, b, k, k, r, t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--height", type=int, default=272)
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--top-k", type=int, default=1024)
    parser.add_argument("--pairs", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=7, help="rounds")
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

    covisible = []  # the repeatability's inputs, as planar_pair_metrics computes them
    for kp0, _d0, kp1, _d1, hom in planar:
        h01 = hom.to(device, torch.float64)
        w01, w10 = warp_points(kp0[None], h01[None])[0], warp_points(kp1[None], invert_homography(h01)[None])[0]
        c0, c1 = in_image(w01, h, w), in_image(w10, h, w)
        covisible.append((kp0[c0], w01[c0], kp1[c1], w10[c1], max(THRESHOLDS)))
    ransac_inputs = []
    for kp0, d0, kp1, d1, hom in planar:  # the in-image matches, as planar_pair_metrics hands them to OpenCV
        m = match_mnn(d0, d1).cpu()
        m0, m1 = kp0.cpu()[m[:, 0]], kp1.cpu()[m[:, 1]]
        inb = in_image(warp_points(m0[None].double(), hom[None])[0], h, w)
        ransac_inputs.append((m0[inb].numpy(), m1[inb].numpy()))
    whole_px = sorted({int(t) for t in THRESHOLDS})
    fns = {
        "planar before": each(lambda *p: planar_pair_metrics_float64(*p, size, THRESHOLDS), planar),
        "planar now": each(lambda *p: planar_pair_metrics(*p, size), planar),
        "planar piped": lambda: [pending.result() for pending in [submit_planar_pair(*p, size) for p in planar]],
        "match before": each(lambda kp0, d0, kp1, d1, hom: _descriptor_matches(d0.cpu(), d1.cpu()), planar),
        "match now": each(lambda kp0, d0, kp1, d1, hom: match_mnn(d0, d1), planar),
        "rep dense": each(_repeated_dense, covisible),
        "rep now": each(repeated_distances, covisible),
        "ransac": lambda: [list(cpu_pool().map(lambda t: ransac_homography(*r, t), whole_px)) for r in ransac_inputs],
        "pose": each(pose_error, poses),
        "pose threads": lambda: list(cpu_pool().map(lambda p: pose_error(*p), poses)),
    }
    times = measure_rounds(fns, device, args.repeats)
    ms = {k: 1000 * median(v) / args.pairs for k, v in times.items()}

    def speed_up(before: str, now: str) -> str:  # the median and range of the ratios within rounds
        ratios = sorted(b / a for b, a in zip(times[before], times[now]))
        return f"{median(ratios):.2f}x ({ratios[0]:.2f}-{ratios[-1]:.2f})"

    rows = [
        ["planar pair, before (CPU float64)", f"{ms['planar before']:.2f}", "1.00x"],
        [f"planar pair, now ({device.type} float32 + CPU RANSAC), each pair waited for", f"{ms['planar now']:.2f}",
         speed_up("planar before", "planar now")],
        ["planar pair, now, RANSAC and repeatability left to CPU threads (as validation does)",
         f"{ms['planar piped']:.2f}", speed_up("planar before", "planar piped")],
        ["descriptor matching of a pair, before (arg-max both ways)", f"{ms['match before']:.3f}", "1.00x"],
        [f"descriptor matching of a pair, now ({device.type})", f"{ms['match now']:.3f}",
         speed_up("match before", "match now")],
        ["repeatability's mutual pairs, dense float32 matrix", f"{ms['rep dense']:.3f}", "1.00x"],
        [f"repeatability's mutual pairs, now ({'KD-tree pairs' if device.type == 'cpu' else 'dense'})",
         f"{ms['rep now']:.3f}", speed_up("rep dense", "rep now")],
        ["the five RANSAC homographies of MHA (CPU threads)", f"{ms['ransac']:.2f}", ""],
        ["pose pair (matching + MAGSAC + recoverPose), one after the other", f"{ms['pose']:.2f}", "1.00x"],
        ["pose pair, the pairs on CPU threads (as validation does)", f"{ms['pose threads']:.2f}",
         speed_up("pose", "pose threads")],
    ]
    before, after, pose, pose_threads = (ms[k] / 1000 for k in ("planar before", "planar piped", "pose",
                                                                  "pose threads"))
    print(f"device {device}, {n} keypoints, {h}x{w}, noise {args.noise} px, {args.pairs} pairs, "
          f"median of {args.repeats} rounds, torch threads {torch.get_num_threads()}")
    print_table(["per pair", "ms", "speed-up (range over rounds)"], rows)
    print(f"\nprojected metric time of one validation of {args.frames} frames (a planar and a real pair each): "
          f"before {args.frames * (before + pose) / 60:.1f} min, "
          f"now {args.frames * (after + pose_threads) / 60:.1f} min")


if __name__ == "__main__":
    main()
