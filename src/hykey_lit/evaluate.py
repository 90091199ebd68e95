"""``python -m hykey_lit.evaluate``: the paper's benchmarks for any detector on any dataset.

    python -m hykey_lit.evaluate --detector runs/demo/checkpoints/last.ckpt --data DIR --split test
    python -m hykey_lit.evaluate --detector sift --data DIR
    python -m hykey_lit.evaluate --compare runs/demo/checkpoints/last.ckpt sift orb --data DIR
    python -m hykey_lit.evaluate --compare hykey=SEED0.ckpt,SEED1.ckpt,SEED2.ckpt sift orb --data DIR
    python -m hykey_lit.evaluate --detector RELEASE/checkpoints/hykey --data RELEASE --protocol reference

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
import math
from pathlib import Path
from typing import Any

from .config_checks import positive_int
from .data import SceneError
from .estimators import DEFAULT_POSE_ESTIMATOR, DEFAULT_POSE_THRESHOLD_PX, POSE_ESTIMATORS, pose_estimator
from .evaluation import EvalConfig, evaluate, make_detector
from .evaluation.compare import PerPair, difference, interval, per_pair
from .evaluation.detectors import CHECKPOINT_HELP, DETECTOR_HELP, detector_option
from .evaluation.protocols import PROTOCOLS, resolve_protocol
from .metrics.intervals import significant_leads
from .training import CheckpointError

TABLE_COLUMNS = [("planar/rep_auc", "Rep AUC"), ("planar/ms_auc", "MS AUC"), ("planar/mma_auc", "MMA AUC"),
                 ("planar/mha_auc", "MHA AUC"), ("pose/maa@5", "mAA@5"), ("pose/maa@10", "mAA@10"),
                 ("pose/maa@20", "mAA@20")]


def _value(metrics: dict[str, float], key: str) -> float | None:
    """The table's number in %, or None where the metric has no pairs (shown as "–", never ranked)."""
    value = metrics.get(key)
    if value is None or not math.isfinite(value):
        return None
    return 100 * value  # every column is a rate: a fraction in the files, percent in the table


def format_table(rows: dict[str, dict[str, float]], markdown: bool = True,
                 pairs: dict[str, dict[str, list[PerPair]]] | None = None) -> str:
    """Rows of detectors in the layout of the paper's Tables 2 and 3; best bold, second underlined.

    With ``pairs`` (per detector and column, the per-pair values) each number gets ± the half-width of its 95%
    interval, and a lead is bold / underlined only when its paired interval over the next detector excludes zero.
    """
    header = ["detector"] + [name for _, name in TABLE_COLUMNS]
    ranks: dict[str, list[float]] = {}
    for key, _ in TABLE_COLUMNS:
        ranks[key] = sorted({v for m in rows.values() if (v := _value(m, key)) is not None}, reverse=True)
    leads = {key: _leads(rows, pairs, key) for key, _ in TABLE_COLUMNS} if pairs else {}
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for name, metrics in rows.items():
        cells = [name]
        for key, _ in TABLE_COLUMNS:
            v = _value(metrics, key)
            if v is None:
                cells.append("–")
                continue
            width = interval(pairs[name][key]) if pairs and pairs.get(name, {}).get(key) else None
            text = f"{v:.2f}" if width is None else f"{v:.2f} ± {width.half_width:.2f}"
            if pairs:
                first, second = leads[key]
                is_first, is_second = name == first, name == second
            else:
                is_first = len(rows) > 1 and bool(ranks[key]) and v == ranks[key][0]
                is_second = len(rows) > 2 and len(ranks[key]) > 1 and v == ranks[key][1]
            if markdown and is_first:
                text = f"**{text}**"
            elif markdown and is_second:
                text = f"<u>{text}</u>"
            cells.append(text)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _leads(rows: dict[str, dict[str, float]], pairs: dict[str, dict[str, list[PerPair]]], key: str
           ) -> tuple[str | None, str | None]:
    """The best detector if its paired lead over the second excludes zero, and the second likewise."""
    ranked = sorted((n for n in rows if _value(rows[n], key) is not None), key=lambda n: -_value(rows[n], key))
    return significant_leads(ranked, lambda a, b: difference(pairs[a][key], pairs[b][key]))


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
            raise SystemExit(f"error: --compare {item!r}: a group is LABEL=CKPT,CKPT,... (a label and at least one "
                             "checkpoint)")
        if any(label == other for other, _ in groups):
            raise SystemExit(f"error: --compare {item!r}: the label {label!r} is given twice")
        groups.append((label, members))
    return groups


def _mean_overall(runs: list[dict[str, float]]) -> dict[str, float]:
    """A group's row: the mean over its runs of every metric all of them have."""
    keys = set.intersection(*(set(r) for r in runs))
    return {k: float(sum(r[k] for r in runs) / len(runs)) for k in sorted(keys)
            if all(isinstance(r[k], (int, float)) for r in runs)}


def differences_table(rows: dict[str, dict[str, float]], pairs: dict[str, dict[str, list[PerPair]]]) -> str:
    """The first row's paired difference against every other row, per column: estimate [95% interval]; "tie"
    where the interval holds zero."""
    names = list(rows)
    first = names[0]
    header = ["", *[f"Δ{name}" for _, name in TABLE_COLUMNS]]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for other in names[1:]:
        cells = [f"{first} − {other}"]
        for key, _ in TABLE_COLUMNS:
            d = difference(pairs[first][key], pairs[other][key])
            cells.append("–" if d is None else d.as_difference())
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--checkpoint", help=CHECKPOINT_HELP)
    group.add_argument("--detector", help=DETECTOR_HELP)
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
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--overwrite", action="store_true", help="recompute cached predictions")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    groups = detector_groups(args.compare) if args.compare else \
        [(None, [detector_option(args.checkpoint, args.detector, "evaluate")])]
    try:
        protocol = resolve_protocol(args.protocol, args.data, top_k=args.top_k, step=args.step)
    except SceneError as err:
        raise SystemExit(f"error: {err}") from None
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
            try:
                detector = make_detector(spec, protocol.top_k, args.device)
            except CheckpointError as err:
                raise SystemExit(f"error: {err}") from None
            if hasattr(detector, "bf16"):
                detector.bf16 = protocol.bf16_autocast
            tested = getattr(detector, "tested_top_k", None)
            if tested is not None and args.top_k is None and tested != protocol.top_k:
                print(f"notice: {detector.name}: fit tested it with {tested} keypoints (model.eval_top_k), the "
                      f"{protocol.name} protocol uses {protocol.top_k}; --top-k {tested} gives fit's table")
            if label is not None:
                name = f"{label}.seed{k}"
            else:
                name = detector.name if detector.name not in table else f"{detector.name}-{len(table)}"
            try:
                results = evaluate(detector, config, Path(args.out) / name, args.overwrite, not args.no_figures,
                                   estimator=estimator)
            except SceneError as err:  # the data: one line naming the file
                raise SystemExit(f"error: {err}") from None
            everything[name] = results
            runs.append((name, results))
            print(f"\n{name}: per scene")
            print(format_table({scene: m for scene, m in results["scenes"].items()}, markdown=False))
            extra = {k: v for k, v in results["overall"].items() if k.startswith("exact/")}
            if extra:
                print("exact matches (ground-truth depth): " + ", ".join(f"{k} {v:.3f}" for k, v in extra.items()))
        row = runs[0][0] if label is None else label
        table[row] = runs[0][1]["overall"] if label is None else _mean_overall([r["overall"] for _, r in runs])
        folders[row] = [name for name, _ in runs]
    seeds = any(len(f) > 1 for f in folders.values())
    print(f"\noverall (± half-width of the 95% interval over the test pairs{' and seeds' if seeds else ''}; "
          "bold/underline: paired lead excludes 0)")
    pairs = {row: {key: [per_pair(Path(args.out) / f, key) for f in runs] for key, _ in TABLE_COLUMNS}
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


if __name__ == "__main__":
    from .cli import run_command

    run_command(main)
