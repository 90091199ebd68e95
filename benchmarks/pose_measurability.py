"""Is relative pose measurable on a dataset with depth? Pose error of exact correspondences.

For every real pair of a split (frame i and i + step of each robotic scene with depth), points on a regular grid of
view 0 are projected into view 2 with the ground-truth depth and poses; the visible ones, with optional Gaussian
localisation noise, go through the benchmark's own estimator (`metrics.pose.pair_pose_error`: USAC-MAGSAC, 1 px).
A dataset on which these give large errors cannot rank detectors by pose. Also prints the pairs' geometry.

    python benchmarks/pose_measurability.py DATA_ROOT [--split test] [--step 4] [--noise 0 0.5 1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hykey_lit.data.formats.scene import discover_scenes, open_scene
from hykey_lit.data.formats.splits import read_splits
from hykey_lit.evaluation.correspondence import project_with_depth, visible_in
from hykey_lit.metrics.pose import pair_pose_error


def exact_matches(depth0: np.ndarray, depth2: np.ndarray, k: np.ndarray, r: np.ndarray, t: np.ndarray,
                  spacing: int = 4) -> tuple[np.ndarray, np.ndarray]:
    h, w = depth0.shape
    yy, xx = np.mgrid[spacing // 2:h:spacing, spacing // 2:w:spacing]
    points = np.stack([xx.ravel(), yy.ravel()], 1).astype(np.float64)
    proj, z, known = project_with_depth(points, depth0, k, k, r, t)
    keep = known & visible_in(depth2, proj, z)
    return points[keep], proj[keep]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("root", help="robotic dataset root (or a folder with robotic/)")
    parser.add_argument("--split", default="test")
    parser.add_argument("--step", type=int, default=4)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.5, 1.0], help="px, std of each axis")
    args = parser.parse_args()
    root = Path(args.root)
    root = root / "robotic" if (root / "robotic").is_dir() else root
    names = read_splits(root, "splits", needed=args.split)[args.split]
    scenes = [open_scene(p, check_values=False) for p in discover_scenes(root) if p.name in names]
    rng = np.random.default_rng(0)
    errors: dict[float, list[float]] = {s: [] for s in args.noise}
    angles, ratios, counts = [], [], []
    for scene in scenes:
        k = scene.K
        for i in range(len(scene) - args.step):
            r, t = scene.relative_pose(i, i + args.step)
            d0, d2 = scene.depth(i), scene.depth(i + args.step)
            m0, m2 = exact_matches(d0, d2, k, r, t)
            counts.append(len(m0))
            angles.append(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))
            ratios.append(np.linalg.norm(t) / np.median(d0[d0 > 0]))
            for sigma in args.noise:
                noisy = m2 + rng.normal(0, sigma, m2.shape) if sigma > 0 else m2
                errors[sigma].append(pair_pose_error(m0, noisy, k, k, r, t))
    print(f"{root} split {args.split}: {len(counts)} real pairs (step {args.step}) in {len(scenes)} scenes")
    print(f"rotation between partners: median {np.median(angles):.1f} deg; |t| / median depth: "
          f"median {np.median(ratios):.3f}; visible grid points per pair: median {np.median(counts):.0f}")
    print("| noise (px) | median error (deg) | mAA@5 | mAA@10 | mAA@20 |")
    print("|---|---|---|---|---|")
    for sigma, e in errors.items():
        e = np.asarray(e)
        print(f"| {sigma:g} | {np.median(e):.2f} | " + " | ".join(f"{100 * np.mean(e <= tau):.1f}"
                                                          for tau in (5, 10, 20)) + " |")


if __name__ == "__main__":
    main()
