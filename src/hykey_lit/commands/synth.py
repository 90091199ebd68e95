"""``python -m hykey_lit.synth --out DIR [--preset tiny|demo|paper] [--seed N]`` writes a synthetic dataset;
``python -m hykey_lit.synth --report DIR`` prints its realism report and saves a PNG sheet."""

from __future__ import annotations

import argparse
import time

from ..cli import command_entry
from ..synth.generate import PRESETS, generate


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.synth", description=__doc__)
    parser.add_argument("--out", help="output folder: DIR/robotic and DIR/invivo are written")
    parser.add_argument("--preset", default="demo", choices=sorted(PRESETS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-noise", action="store_true", help="noise-free sensor (for tests of the physics)")
    parser.add_argument("--report", metavar="DIR", help="print the realism report of a generated dataset")
    parser.add_argument("--sheet", metavar="PNG",
                        help="with --report: where to save the sheet (default DIR/synth_report.png)")
    args = parser.parse_args(argv)
    if args.report:
        from ..synth.report import report

        report(args.report, out=args.sheet)
        return
    if not args.out:
        parser.error("--out DIR is required (or --report DIR)")
    start = time.perf_counter()
    roots = generate(args.out, args.preset, args.seed, noise=not args.no_noise)
    print(f"wrote {roots['robotic']} and {roots['invivo']} in {time.perf_counter() - start:.0f} s")
    print(f"train on it: python -m hykey_lit.fit --data.robotic_root {roots['robotic']} "
          f"--data.invivo_root {roots['invivo']}")


cli = command_entry(main)


if __name__ == "__main__":
    cli()
