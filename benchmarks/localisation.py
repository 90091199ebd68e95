"""Where a checkpoint's localisation goes: its planar metrics on the same test pairs under DKD settings at test time
(soft-argmax temperature, sub-pixel refinement: the quadratic vertex, and the network's learned refinement where it
has one), one row each, beside SIFT.

    python benchmarks/localisation.py --checkpoint runs/demo/checkpoints --data DIR [--max-frames 120]
        [--temperatures 0.02 0.05 0.1 0.2] [--top-k 300] [--out runs/localisation]

Rows: the mean reprojection error (px) of the correct matches (within 3 px) and its median and 90th percentile,
the mean offset (a bias of the coordinates: a constant shift shows here, not in the spread), MMA@1 and MHA@1 in
%. The training temperature is the checkpoint's (the paper's 0.1); the network's weights never change.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _measure import print_table
from hykey_lit.evaluation import EvalConfig, evaluate
from hykey_lit.evaluation.detectors import ClassicalDetector, LearnedDetector
from hykey_lit.evaluation.protocols import resolve_protocol


def _row(name: str, overall: dict[str, float]) -> list[str]:
    return [name, *(f"{overall[f'planar/{k}@3']:.3f}" for k in ("loc", "loc_median", "loc_p90")),
            f"({overall['planar/loc_dx@3']:+.3f}, {overall['planar/loc_dy@3']:+.3f})",
            *(f"{100 * overall[f'planar/{k}@1']:.2f}" for k in ("mma", "mha")),
            f"{100 * overall['planar/rep_auc']:.2f}"]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--max-frames", type=int, default=120, help="planar pairs per source (the same for every row)")
    parser.add_argument("--temperatures", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.2])
    parser.add_argument("--top-k", type=int, default=300)
    parser.add_argument("--out", default="runs/localisation")
    args = parser.parse_args(argv)
    protocol = resolve_protocol(None, args.data, top_k=args.top_k)
    config = EvalConfig(data=args.data, step=protocol.step, top_k=args.top_k, max_frames=args.max_frames,
                        protocol=protocol.name)
    out = Path(args.out)
    rows = []
    cases = [(f"soft-argmax T={t:g}", t, "soft-argmax") for t in args.temperatures]
    cases.append(("quadratic (T=0.1 dispersity)", 0.1, "quadratic"))
    if LearnedDetector(args.checkpoint, args.top_k).subpixel == "quadratic-learned":  # it has a learned refinement
        cases += [("learned refinement (T=0.1)", 0.1, "learned"), ("quadratic, then learned", 0.1, "quadratic-learned")]
    for name, temperature, subpixel in cases:
        detector = LearnedDetector(args.checkpoint, args.top_k, subpixel=subpixel)
        detector.network.temperature = temperature
        folder = out / f"{subpixel}-T{temperature:g}"  # a folder (and cache) per setting: the cache key has no T
        results = evaluate(detector, config, folder, overwrite=True, figures=False, progress=False)
        rows.append(_row(name, results["overall"]))
        print("  measured", name, flush=True)
    sift = evaluate(ClassicalDetector("sift", args.top_k), config, out / "sift", figures=False, progress=False)
    rows.append(_row("SIFT", sift["overall"]))
    print()
    print_table(["detector", "loc (px)", "median (px)", "p90 (px)", "mean offset (px)", "MMA@1 (%)", "MHA@1 (%)",
                 "Rep AUC (%)"], rows)


if __name__ == "__main__":
    main()
