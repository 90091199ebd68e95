"""Any per-pair metric of an ``evaluate --compare`` folder with the intervals of its table, for the metrics its
table leaves out (MMA@1, MHA@1, ...): each group's mean ± the 95% interval over its seeds and the pairs, and
its paired difference against the last group.

    python benchmarks/paired_intervals.py --out runs/eval --groups full-res paper sift \\
        --metrics planar/mma@1 planar/mha@1 planar/loc@3 pose/maa@10

A group is the label of a ``LABEL=CKPT,...`` item (its folders ``LABEL.seed<k>``) or a single detector's folder.
Rates in %, the localisation in px (``metrics/names.py``'s scales); the intervals are ``metrics/intervals.py``'s.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _measure import print_table
from hykey_lit.metrics.intervals import pair_kind, runs_difference, runs_interval
from hykey_lit.metrics.pair_files import pair_values, read_pair_file


def _scale(key: str) -> float:
    return 1.0 if "/loc" in key else 100.0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="the --out folder of evaluate --compare")
    parser.add_argument("--groups", nargs="+", required=True, help="labels or detector folders; the last is the "
                                                                   "reference of the differences")
    parser.add_argument("--metrics", nargs="+", default=["planar/mma@1", "planar/mha@1"])
    args = parser.parse_args(argv)
    out = Path(args.out)
    folders = {g: sorted(out.glob(f"{g}.seed*")) or [out / g] for g in args.groups}
    rows = []
    for key in args.metrics:
        kind = pair_kind(key)
        runs = {g: [pair_values(read_pair_file(f / f"{kind}.csv"), key, _scale(key)) for f in fs]
                for g, fs in folders.items()}
        reference = args.groups[-1]
        for g in args.groups:
            interval = runs_interval(runs[g])
            diff = runs_difference(runs[g], runs[reference]) if g != reference else None
            rows.append([key, g, str(len(runs[g])), "–" if interval is None else
                         f"{interval.estimate:.2f} ± {interval.half_width:.2f}",
                         "" if diff is None else diff.as_difference()])
    print_table(["metric", "group", "seeds", "mean ± 95%", f"paired difference vs {args.groups[-1]}"], rows)


if __name__ == "__main__":
    main()
