"""Compute per-band normalisation stats for a dataset (docs/decisions.md).

    python -m hykey_lit.data.stats ROOT [ROOT ...] --out band_stats.npz [--radiometric]

1st/99th percentiles over ``frames_per_scene`` evenly spaced frames of every scene and ``pixels_per_frame``
random pixels each (the reference's recipe: 30 frames, 4000 pixels, seed 42).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..cli import command_entry
from ..data.formats.normalisation import save_band_stats
from ..data.formats.scene import discover_scenes, open_scene
from ..data.stats import compute_band_stats


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.data.stats", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("roots", nargs="+", type=Path, help="dataset roots (folders of scenes)")
    parser.add_argument("--out", type=Path, required=True, help="output .npz")
    parser.add_argument("--radiometric", action="store_true", help="stats of white/dark-calibrated reflectance")
    parser.add_argument("--frames-per-scene", type=int, default=30)
    parser.add_argument("--pixels-per-frame", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=42)
    args = parser.parse_args(argv)
    scenes = [open_scene(p, radiometric=args.radiometric, check_values=False)
              for root in args.roots for p in discover_scenes(root)]
    stats = compute_band_stats(scenes, args.frames_per_scene, args.pixels_per_frame, args.seed)
    meta = {"percentiles": [1, 99], "frames_per_scene": args.frames_per_scene,
            "pixels_per_frame": args.pixels_per_frame, "seed": args.seed, "scenes": [s.name for s in scenes]}
    key = {"reflectance": stats} if args.radiometric else {"raw": stats}
    save_band_stats(args.out, meta=meta, **key)
    print(f"wrote {args.out}: lo {np.round(stats.lo, 3).tolist()}\n  hi {np.round(stats.hi, 3).tolist()}")


cli = command_entry(main)


if __name__ == "__main__":
    cli()
