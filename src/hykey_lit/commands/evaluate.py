"""``python -m hykey_lit.evaluate``: the paper's benchmarks for any detector on any dataset.

    python -m hykey_lit.evaluate --checkpoint runs/demo/checkpoints --data DIR --split test
    python -m hykey_lit.evaluate --detector sift --data DIR
    python -m hykey_lit.evaluate --compare runs/demo/checkpoints sift orb --data DIR
    python -m hykey_lit.evaluate --compare hykey=SEED0.ckpt,SEED1.ckpt,SEED2.ckpt sift orb --data DIR
    python -m hykey_lit.evaluate --checkpoint RELEASE/checkpoints/hykey --data RELEASE --protocol reference

Synthetic-homography pairs (paper warp preset, no photometric change, deterministic) give Rep / MS / MMA /
MHA at 1, 3, 5, 10, 20 px and their AUC; real pairs (frame step ``--step``) give relative pose mAA@5/10/20
(USAC-MAGSAC essential matrix, failures count), and with ground-truth depth the exact-match precision and
recall. Tables are printed per scene and overall and written with CSV, JSON and figures to ``--out``. A
``--compare`` item ``LABEL=CKPT,CKPT,...`` is one recipe trained with several seeds: one row, the mean of its
runs, its intervals over seeds and pairs; the first row's paired differences against every other follow the table.
Predictions are cached per (detector, config, dataset) under ``--out/cache`` and reused only when all
three match; ``--overwrite`` recomputes them.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..cli import command_entry
from ..config_checks import ConfigError, positive_int
from ..estimators import DEFAULT_POSE_ESTIMATOR, DEFAULT_POSE_THRESHOLD_PX, POSE_ESTIMATORS, pose_estimator
from ..evaluation import EvalConfig, evaluate, make_detector
from ..evaluation.compare import per_pair
from ..evaluation.detectors import LearnedDetector, add_detector_options, add_subpixel_option, detector_option
from ..evaluation.protocols import PROTOCOLS, resolve_protocol
from ..evaluation.tables import differences_table, format_table, mean_overall
from ..metrics.names import COMPARE


def detector_groups(items: list[str]) -> list[tuple[str | None, list[str]]]:
    """``--compare`` items as (label, members): a detector alone (label None), or ``LABEL=CKPT,CKPT,...``, the
    seeds of one recipe."""
    groups: list[tuple[str | None, list[str]]] = []
    for item in items:
        label, sep, rest = item.partition("=")
        if not sep or "/" in label:  # a path that holds '=' is a path
            groups.append((None, [item]))
            continue
        members = [m for m in rest.split(",") if m]
        if not label or not members:
            raise ConfigError(f"--compare {item!r}: a group is LABEL=CKPT,CKPT,... (a label and at least one "
                              "checkpoint)")
        if any(label == other for other, _ in groups):
            raise ConfigError(f"--compare {item!r}: the label {label!r} is given twice")
        groups.append((label, members))
    return groups


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    group = add_detector_options(parser)
    group.add_argument("--compare", nargs="+", help="several detectors (checkpoints or classical names), one table")
    parser.add_argument("--data", required=True, help="a dataset root (or a folder with robotic/ and invivo/)")
    parser.add_argument("--split", default="test", help="a split name (test, val, train) or the path of a split "
                                                        "file of either form (a list, or the release's "
                                                        "configs/test_set.yaml)")
    parser.add_argument("--out", default="runs/eval", help="output folder (one sub-folder per detector)")
    parser.add_argument("--protocol", choices=sorted(PROTOCOLS), default=None,
                        help="paper (1,024 keypoints, step 25, every frame; the default on real data), reference "
                             "(the released evaluator: 400 keypoints, first 500 frames per scene, step 25, "
                             "larger-motion partner, whole counts, bf16 on a GPU), demo (step 6; the default on "
                             "generated data)")
    parser.add_argument("--step", type=positive_int, default=None, help="frame step of real pairs (overrides the "
                                                                        "protocol's)")
    parser.add_argument("--top-k", type=positive_int, default=None, help="keypoint budget (overrides the protocol's)")
    parser.add_argument("--max-frames", type=positive_int, default=None, help="at most this many pairs per source")
    parser.add_argument("--band-stats", default=None,
                        help="band stats file for the cubes (default: a checkpoint's own, the camera's for sift/orb)")
    parser.add_argument("--estimator", choices=sorted(POSE_ESTIMATORS), default=DEFAULT_POSE_ESTIMATOR,
                        help="the relative pose's robust estimator: opencv (USAC-MAGSAC, the reference's) or "
                             "poselib (LO-RANSAC with refinement; pip install poselib)")
    parser.add_argument("--estimator-threshold", type=float, default=DEFAULT_POSE_THRESHOLD_PX, metavar="PX",
                        help="its inlier threshold in pixels (default 1)")
    add_subpixel_option(parser)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--overwrite", action="store_true", help="recompute cached predictions")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    groups = detector_groups(args.compare) if args.compare else \
        [(None, [detector_option(args.checkpoint, args.detector, "evaluate")])]
    protocol = resolve_protocol(args.protocol, args.data, top_k=args.top_k, step=args.step)
    config = EvalConfig(data=args.data, split=args.split, step=protocol.step, top_k=protocol.top_k,
                        max_frames=args.max_frames, band_stats=args.band_stats, protocol=protocol.name,
                        frames_per_scene=protocol.frames_per_scene, partner_rule=protocol.partner_rule,
                        whole_counts=protocol.whole_counts)
    estimator = pose_estimator(args.estimator, args.estimator_threshold)
    print(f"protocol {protocol.name}: {protocol.top_k} keypoints, real pairs {protocol.step} frames apart "
          f"({protocol.partner_rule}), {protocol.frames_per_scene or 'all'} frames per scene"
          f"{', whole counts' if protocol.whole_counts else ''}"
          f"{', bf16 on a GPU' if protocol.bf16_autocast else ''}; pose by {estimator.name} at "
          f"{estimator.threshold_px:g} px")
    table: dict[str, dict[str, float]] = {}
    everything = {}
    folders: dict[str, list[str]] = {}  # row -> the output folder of each of its runs
    for label, members in groups:
        runs = []
        for k, spec in enumerate(members):
            detector = make_detector(spec, protocol.top_k, args.device, args.subpixel)
            tested = None
            if isinstance(detector, LearnedDetector):
                detector.bf16 = protocol.bf16_autocast
                tested = detector.tested_top_k
            if tested is not None and args.top_k is None and tested != protocol.top_k:
                print(f"notice: {detector.name}: fit tested it with {tested} keypoints (model.eval_top_k), the "
                      f"{protocol.name} protocol uses {protocol.top_k}; --top-k {tested} gives fit's table")
            if label is not None:
                name = f"{label}.seed{k}"
            else:
                name = detector.name if detector.name not in table else f"{detector.name}-{len(table)}"
            results = evaluate(detector, config, Path(args.out) / name, args.overwrite, not args.no_figures,
                               estimator=estimator)
            everything[name] = results
            runs.append((name, results))
            print(f"\n{name}: per scene")
            print(format_table({scene: m for scene, m in results["scenes"].items()}, markdown=False))
            extra = {k: v for k, v in results["overall"].items() if k.startswith("exact/")}
            if extra:
                print("exact matches (ground-truth depth): " + ", ".join(f"{k} {v:.3f}" for k, v in extra.items()))
        row = runs[0][0] if label is None else label
        table[row] = runs[0][1]["overall"] if label is None else mean_overall([r["overall"] for _, r in runs])
        folders[row] = [name for name, _ in runs]
    seeds = any(len(f) > 1 for f in folders.values())
    print(f"\noverall (± half-width of the 95% interval over the test pairs{' and seeds' if seeds else ''}; "
          "bold/underline: paired lead excludes 0)")
    pairs = {row: {m.key: [per_pair(Path(args.out) / f, m) for f in runs] for m in COMPARE}
             for row, runs in folders.items()}
    text = format_table(table, pairs=pairs)
    if seeds:
        text += "\n\nSeeds: " + "; ".join(f"{row} {len(runs)}" for row, runs in folders.items() if len(runs) > 1)
    if len(table) > 1:
        text += "\n\nPaired differences (95% interval over the shared pairs and the seeds):\n\n" + \
            differences_table(table, pairs)
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / ("compare.md" if args.compare else f"{next(iter(table))}.md")).write_text(text + "\n")
    return everything


cli = command_entry(main)


if __name__ == "__main__":
    cli()
