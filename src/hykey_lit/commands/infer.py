"""``python -m hykey_lit.infer``: one pair in, a match figure out, the numbers printed.

    python -m hykey_lit.infer --checkpoint runs/demo/checkpoints --scene DIR --index 0 --out matches.png
    python -m hykey_lit.infer --detector sift --scene DIR --index 0 --pair real --step 4 --out matches.png

``--pair planar`` (default) matches frame ``index`` with its synthetic homography warp (the evaluation's
deterministic ``paper`` warp): matches green within ``--threshold`` px, red beyond, title with MMA.
``--pair real`` matches it with the frame ``--step`` later (earlier at the end of the scene): matches
coloured by their Sampson distance to the ground-truth epipolar geometry, with a few epipolar lines.
"""

from __future__ import annotations

import argparse

from ..cli import command_entry
from ..config_checks import positive_int
from ..evaluation import make_detector
from ..evaluation.detectors import add_detector_options
from ..evaluation.one_pair import check_image_path, infer_pair


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.infer", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_detector_options(parser, "a classical detector: sift, orb (the cube's pseudo-RGB)", ["sift", "orb"])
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
    detector = make_detector(args.checkpoint or args.detector, args.top_k, args.device)
    return infer_pair(detector, args.scene, args.index, args.pair, args.step, args.threshold, args.out,
                      args.band_stats)


cli = command_entry(main)


if __name__ == "__main__":
    cli()
