"""``python -m hykey_lit.infer``: one pair in, a match figure out, the numbers printed.

    python -m hykey_lit.infer --checkpoint runs/demo/checkpoints/last.ckpt --scene DIR --index 0 --out matches.png
    python -m hykey_lit.infer --detector sift --scene DIR --index 0 --pair real --step 4 --out matches.png

``--pair planar`` (default) matches frame ``index`` with its synthetic homography warp (the evaluation's
deterministic ``paper`` warp): matches green within ``--threshold`` px, red beyond, title with MMA.
``--pair real`` matches it with the frame ``--step`` later (earlier at the end of the scene): matches
coloured by their Sampson distance to the ground-truth epipolar geometry, with a few epipolar lines.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .config_checks import ConfigError, positive_int
from .data import PairDataset, open_scene
from .evaluation import make_detector
from .geometry import fundamental_from_pose, sampson_distance, warp_points
from .training import CheckpointError
from .viz import correctness_colours, error_colours, plot_matches, pseudo_rgb


def infer_pair(detector: Any, scene_dir: str | Path, index: int, pair: str = "planar", step: int = 25,
               threshold: float = 3.0, out: str | Path = "matches.png", band_stats: str | None = None
               ) -> dict[str, float]:
    """Detect, match and draw one pair; returns the numbers of the title. The cube is normalised with
    ``band_stats`` (a file), else with the stats the detector was trained on, else the camera's."""
    stats = band_stats if band_stats is not None else getattr(detector, "band_stats", None)
    scene = open_scene(scene_dir, check_values=False, band_stats=stats)
    if not 0 <= index < len(scene):
        raise ConfigError(f"--index {index}: the scene {scene.name} has frames 0 to {len(scene) - 1}")
    real = pair == "real"
    dataset = PairDataset([scene], source=scene.kind, with_partner=real, warp="paper", augment_strength=0.0,
                          partner_offset=step, seed=43, stack_rgb=getattr(detector, "stack_rgb", False))
    sample = dataset[(index, 0)]
    other = sample["image2"] if real else sample["image1"]
    p0, p1 = detector.detect([sample["image0"], other])
    m = detector.match(p0["descriptors"], p1["descriptors"])
    a, b = p0["keypoints"][m[:, 0]], p1["keypoints"][m[:, 1]]
    name = getattr(detector, "name", "detector")
    counts = f"{len(p0['keypoints'])}/{len(p1['keypoints'])} keypoints, {len(m)} matches"
    if real:
        f = fundamental_from_pose(*(sample[k].double() for k in ("K0", "K2", "R_02", "t_02")))
        errors = sampson_distance(torch.from_numpy(a)[None], torch.from_numpy(b)[None], f[None])[0].numpy() \
            if len(m) else np.zeros(0)
        median = float(np.median(errors)) if len(m) else float("nan")
        title = f"{name}: {counts}, median Sampson {median:.2f} px (real motion, frames {sample['frame0']}" \
                f"-{sample['frame2']})"
        lines = (np.concatenate([a[:5], np.ones((min(5, len(a)), 1))], 1) @ f.numpy().T) if len(a) else None
        colours, numbers = error_colours(errors, 2 * threshold), {"median_sampson_px": median}
    else:
        warped = warp_points(torch.from_numpy(a)[None], sample["H_01"].double()[None])[0].numpy() if len(m) else a
        errors = np.linalg.norm(warped - b, axis=1) if len(m) else np.zeros(0)
        mma = float((errors <= threshold).mean()) if len(m) else 0.0
        title = f"{name}: {counts}, MMA@{threshold:g}px = {100 * mma:.1f}%"
        lines, colours, numbers = None, correctness_colours(errors, threshold), {"mma": mma}
    plot_matches(pseudo_rgb(sample["image0"]), pseudo_rgb(other), a, b, colours, title=title, path=str(out),
                 keypoints0=p0["keypoints"], keypoints1=p1["keypoints"], lines1=lines)
    print(title)
    print(f"saved {out}")
    return {"keypoints0": len(p0["keypoints"]), "keypoints1": len(p1["keypoints"]), "matches": len(m), **numbers}


def check_image_path(out: str | Path) -> None:
    """A figure path matplotlib can write, in a folder that exists or can be made (before any work)."""
    from matplotlib.figure import Figure

    kinds = Figure().canvas.get_supported_filetypes()
    suffix = Path(out).suffix.lower().lstrip(".")
    if suffix not in kinds:
        raise ConfigError(f"--out {out}: not an image type matplotlib writes (one of {', '.join(sorted(kinds))})")


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.infer", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="a checkpoint of fit")
    source.add_argument("--detector", choices=["sift", "orb"], help="a classical detector instead")
    parser.add_argument("--scene", required=True, help="a scene folder")
    parser.add_argument("--index", type=int, default=0, help="position of the frame in the scene")
    parser.add_argument("--pair", choices=["planar", "real"], default="planar")
    parser.add_argument("--step", type=positive_int, default=25, help="frame step of a real pair")
    parser.add_argument("--threshold", type=float, default=3.0, help="px: a planar match is correct within it")
    parser.add_argument("--top-k", type=positive_int, default=1024)
    parser.add_argument("--band-stats", default=None,
                        help="band stats file (default: the checkpoint's own, the camera's for sift/orb)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", default="matches.png")
    args = parser.parse_args(argv)
    check_image_path(args.out)
    try:
        detector = make_detector(args.checkpoint or args.detector, args.top_k, args.device)
    except CheckpointError as err:
        raise SystemExit(f"error: {err}") from None
    return infer_pair(detector, args.scene, args.index, args.pair, args.step, args.threshold, args.out,
                      args.band_stats)


if __name__ == "__main__":
    from .cli import run_command

    run_command(main)
