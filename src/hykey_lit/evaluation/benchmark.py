"""The evaluation benchmark: export predictions once (cached per detector, config and dataset), then
compute planar and pose metrics per scene and overall, and write CSV, JSON and figures."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import stat
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..atomic import atomic_write_text
from ..data import HyKeyDataModule, SceneError, discover_scenes, open_scene, read_splits
from ..data.formats.splits import read_split, split_path
from ..data.pairs.samplers import evenly_spaced
from ..estimators import RelativePoseEstimator
from ..metrics import THRESHOLDS, PlanarMetrics, PoseMetrics
from ..metrics.pose import FAILURE_DEG
from ..metrics.scoring import PairScores
from ..progress import progress_bar
from ..viz import match_figure, pseudo_rgb
from .correspondence import exact_match_precision_recall
from .detectors import EvaluatedDetector
from .prediction_cache import UnusableCache, load_predictions, save_predictions

CACHE_VERSION = 4  # part of the cache key: a new value never reads an older cache


@dataclass(frozen=True)
class EvalConfig:
    data: str
    split: str = "test"
    step: int = 25
    top_k: int = 1024
    max_frames: int | None = None
    warp: str = "paper"
    seed: int = 0
    band_stats: str | None = None  # a stats file; None: the detector's own (a checkpoint's), else the data's
    protocol: str = "custom"  # the name of the protocol these values come from (``protocols.py``)
    frames_per_scene: int | None = None  # the first N frames of each scene only
    partner_rule: str = "forward"  # the real partner: +step, or of +-step the side of larger motion
    whole_counts: bool = False  # demosaiced cubes cast back to integer counts (the release's loader)


def dataset_roots(root: str | Path) -> dict[str, str]:
    """``root/robotic`` and ``root/invivo`` if present; else ``root`` itself, robotic if its scenes have poses."""
    root = Path(root)
    found = {s: str(root / s) for s in ("robotic", "invivo") if (root / s).is_dir()}
    if found:
        return found
    scenes = discover_scenes(root)
    robotic = any((p / "hsi_poses.csv").exists() for p in scenes)
    return {"robotic" if robotic else "invivo": str(root)}


def data_fingerprint(root: str | Path, split: str = "test") -> str:
    """A digest of the files an evaluation of ``split`` reads: under each dataset root, every file but those of
    scenes outside the split, by relative path, size, modification time and the first and last 4 kB of its
    content. A frame rewritten in place (same name, even the same size and time) changes it, so the cache never
    serves predictions of other data. A file that is not a regular file (a FIFO, a socket, a device) is counted
    by name and kind, never opened: the scene checks refuse it when it is read. A symlink loop or an unreadable
    entry is the ``SceneError`` naming it."""
    digest = hashlib.sha1()
    seen: set[str] = set()  # real paths of the folders read: a folder linking to itself is read once
    for base in sorted(dataset_roots(root).values()):
        wanted = set(read_splits(base, needed=split)[split])
        others = {p.name for p in discover_scenes(base)} - wanted
        stack = [Path(base)]
        while stack:
            folder = stack.pop()
            real = os.path.realpath(folder)
            if real in seen:
                continue
            seen.add(real)
            try:
                with os.scandir(folder) as entries:
                    listed = sorted(entries, key=lambda e: e.name)
                for entry in listed:
                    name = os.path.relpath(entry.path, base)
                    if entry.is_dir(follow_symlinks=True):
                        if name not in others:
                            stack.append(Path(entry.path))
                    elif entry.is_file(follow_symlinks=True):
                        digest.update(_file_print(Path(entry.path), name))
                    else:
                        kind = stat.S_IFMT(os.stat(entry.path).st_mode) if os.path.exists(entry.path) else "dangling"
                        digest.update(f"{name}|special|{kind}\n".encode())
            except OSError as err:
                where = Path(err.filename) if err.filename else folder
                raise SceneError(where, f"cannot be read ({err.strerror or err}; a symlink loop?)") from err
    return digest.hexdigest()[:16]


def _file_print(path: Path, name: str) -> bytes:
    info = path.stat()
    with open(path, "rb") as f:
        head = f.read(4096)
        if info.st_size > 8192:
            f.seek(-4096, os.SEEK_END)
        tail = f.read(4096)
    content = hashlib.sha1(head + tail).hexdigest()
    return f"{name}|{info.st_size}|{info.st_mtime_ns}|{content}\n".encode()


def _cache_key(identity: dict[str, Any], config: EvalConfig) -> str:
    """Every input of a prediction: the detector, the config, the data's files, and the content of a band stats
    file and of a split file given by its path (files outside the dataset, rewritten under the same name)."""
    stats = None
    if config.band_stats is not None and Path(config.band_stats).is_file():
        # the arrays, not the file's bytes: an .npz written anew holds the time of writing
        with np.load(config.band_stats, allow_pickle=False) as data:
            stats = hashlib.sha1(b"".join(k.encode() + data[k].tobytes() for k in sorted(data.files))).hexdigest()
    # the scenes it lists in its order (the order of the pairs), not its bytes: the fingerprint reads their files
    split = split_path(config.split)
    scenes = read_split(split) if split is not None else None
    blob = json.dumps({"detector": identity, "config": asdict(config), "version": CACHE_VERSION,
                       "data": data_fingerprint(config.data, config.split), "band_stats": stats,
                       **({"split_scenes": scenes} if scenes is not None else {})}, sort_keys=True)
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


def _datasets(config: EvalConfig, with_rgb: bool = False, stack_rgb: bool = False
              ) -> list[tuple[str, Any, list[int]]]:
    roots = dataset_roots(config.data)
    dm = HyKeyDataModule(robotic_root=roots.get("robotic"), invivo_root=roots.get("invivo"), warp=config.warp,
                         eval_partner_offset=config.step, num_workers=0, seed=config.seed,
                         band_stats=config.band_stats, whole_counts=config.whole_counts,
                         eval_partner_rule=config.partner_rule, with_rgb=stack_rgb)
    out = []
    for source in roots:
        ds = dm.dataset(source, config.split)
        ds.with_rgb = with_rgb
        first = [i for i, (_, position) in enumerate(ds.index)
                 if config.frames_per_scene is None or position < config.frames_per_scene]
        out.append((source, ds, [first[i] for i in evenly_spaced(len(first), config.max_frames)]))
    return out


def export_predictions(detector: EvaluatedDetector, config: EvalConfig, cache_dir: Path, overwrite: bool = False,
                       progress: bool = True) -> list[dict[str, Any]]:
    """Detections for every evaluation pair, from the cache when the detector, config and data match.

    The cache is ``<detector>-<key>.npz`` (``prediction_cache``: plain arrays, read without pickle) with its
    sidecar ``<detector>-<key>.json`` saying what it holds; a cache file that cannot be read back is replaced."""
    cache_key = _cache_key(detector.identity(), config)
    path = cache_dir / f"{detector.name}-{cache_key}.npz"
    if path.exists() and not overwrite:
        try:
            return _usable(load_predictions(path), config)
        except UnusableCache as err:
            print(f"notice: {path}: not a usable prediction cache ({err}); computing the predictions again")
    records = []
    rgb, stack = detector.modality == "rgb", detector.stack_rgb
    jobs = [(source, ds, i) for source, ds, indices in _datasets(config, rgb, stack) for i in indices]
    for source, ds, i in progress_bar(jobs, desc=f"evaluate {detector.name}", unit="pair", disable=not progress):
        sample = ds[(i, 0)]
        if rgb and "rgb0" not in sample:
            scene = ds.scenes[ds.index[i][0]]
            raise SceneError(scene.path / "RGB", f"{detector.name} needs the RGB camera's frames: "
                                                 f"{scene.rgb_note or 'the scene has no RGB/ folder'}")
        view = "rgb" if rgb else "image"
        cubes = [sample[f"{view}0"], sample[f"{view}1"]] + ([sample[f"{view}2"]] if "image2" in sample else [])
        found = detector.detect(cubes)
        record = {"source": source, "scene": sample["scene"], "frame0": sample["frame0"],
                  "H_01": sample["H_01"].double().numpy(), "size": tuple(sample["image0"].shape[-2:]),
                  "pred": found}
        if "image2" in sample:
            record.update({"frame2": sample["frame2"], "K0": sample["K0"].double().numpy(),
                           "K2": sample["K2"].double().numpy(), "R_02": sample["R_02"].double().numpy(),
                           "t_02": sample["t_02"].double().numpy()})
        records.append(record)
    save_predictions(path, records)
    atomic_write_text(path.with_suffix(".json"),
                      json.dumps({"detector": detector.identity(), "config": asdict(config)}, indent=1))
    return records


def _usable(records: list[dict[str, Any]], config: EvalConfig) -> list[dict[str, Any]]:
    """Cached records that name this data's roots and plain scene names (a crafted file could name others)."""
    roots = dataset_roots(config.data)
    for rec in records:
        if rec["source"] not in roots or Path(rec["scene"]).name != rec["scene"] or rec["scene"] in ("", ".", ".."):
            raise UnusableCache(f"a record names {rec['source']}/{rec['scene']}, not a scene of {config.data}")
    return records


def with_detector_band_stats(detector: EvaluatedDetector, config: EvalConfig, out: Path) -> EvalConfig:
    """The config with the band stats the detector was trained on (written to ``out/band_stats.npz``), unless
    the config names a file."""
    stats = detector.band_stats
    if config.band_stats is not None or stats is None:
        return config
    from ..data import save_band_stats

    roots = dataset_roots(config.data).values()
    own = [Path(r) / f for r in roots for f in ("band_stats.npz", "configs/band_stats.npz") if (Path(r) / f).is_file()]
    if own:  # the data's own stats (a conversion's, the release's) are not the ones used: say so once
        print(f"notice: {detector.name} normalises the cubes with the band stats it was trained with; the data's "
              f"own {own[0]} is not used (--band-stats {own[0]} uses it)")

    path = out / "band_stats.npz"
    key = "reflectance" if detector.radiometric else "raw"
    save_band_stats(path, **{key: stats}, meta={"from": str(detector.path or detector.name)})
    return replace(config, band_stats=str(path))


def evaluate(detector: EvaluatedDetector, config: EvalConfig, out: Path, overwrite: bool = False, figures: bool = True,
             progress: bool = True, estimator: RelativePoseEstimator | None = None) -> dict[str, Any]:
    """Run the benchmark; returns ``{"overall": {...}, "scenes": {scene: {...}}, "estimator": {...}}`` and writes
    files to ``out``. ``estimator``: the relative pose's (default: OpenCV's USAC-MAGSAC at 1 px)."""
    out.mkdir(parents=True, exist_ok=True)
    config = with_detector_band_stats(detector, config, out)
    records = export_predictions(detector, config, out / "cache", overwrite, progress)
    planar = {"overall": PlanarMetrics(THRESHOLDS)}
    pose = {"overall": PoseMetrics()}
    scores = PairScores(THRESHOLDS, estimator=estimator)  # the same scoring core as validation and test
    exact: list[dict[str, float]] = []
    scene_cache: dict[str, Any] = {}
    roots = dataset_roots(config.data)
    for rec in records:
        scene = rec["scene"]
        planar.setdefault(scene, PlanarMetrics(THRESHOLDS))
        p0, p1 = rec["pred"][0], rec["pred"][1]
        matches = detector.match(p0, p1)
        scores.planar(torch.from_numpy(p0["keypoints"]), torch.from_numpy(p1["keypoints"]),
                      torch.from_numpy(rec["H_01"]), rec["size"], [planar["overall"], planar[scene]],
                      matches=torch.from_numpy(matches), scene=scene, frame0=rec["frame0"])
        if "frame2" in rec:
            p2 = rec["pred"][2]
            m = detector.match(p0, p2)
            pose.setdefault(scene, PoseMetrics())
            scores.pose(p0["keypoints"], p2["keypoints"], m, rec["K0"], rec["K2"], rec["R_02"], rec["t_02"],
                        [pose["overall"], pose[scene]], scene=scene, frame0=rec["frame0"], frame2=rec["frame2"])
            if scene not in scene_cache:
                scene_cache[scene] = open_scene(Path(roots[rec["source"]]) / scene, check_values=False)
            sc = scene_cache[scene]
            exact.append(exact_match_precision_recall(sc, rec, m) if sc.has_depth else {})
    planar_rows, pose_rows = scores.resolve()
    for row, extra in zip(pose_rows, exact):
        row.update(failed=row["error_deg"] >= FAILURE_DEG, **extra)
    results: dict[str, Any] = {"detector": detector.name, "config": asdict(config),
                               "estimator": scores.estimator.describe(), "scenes": {}}
    for key in planar:
        values = {f"planar/{k}": float(v) for k, v in planar[key].compute().items()}
        if key in pose and pose[key].update_count:  # no real pairs: no pose numbers, not 0%
            values.update({f"pose/{k}": float(v) for k, v in pose[key].compute().items()})
        if key == "overall":
            precision = [r["exact_precision"] for r in pose_rows if "exact_precision" in r]
            recall = [r["exact_recall"] for r in pose_rows if "exact_recall" in r]
            if precision:
                values["exact/precision@3"] = float(np.mean(precision))
                values["exact/recall@3"] = float(np.mean(recall))
                loc = [r["exact_loc"] for r in pose_rows if np.isfinite(r.get("exact_loc", np.nan))]
                if loc:  # no correct exact match: no localisation
                    values["exact/loc@3"] = float(np.mean(loc))
            results["overall"] = values
        else:
            results["scenes"][key] = values
    _write_csv(out / "planar.csv", planar_rows)
    _write_csv(out / "pose.csv", pose_rows)
    (out / "summary.json").write_text(json.dumps(results, indent=1))
    _write_csv(out / "scene_summary.csv", [{"scene": s, **v} for s, v in results["scenes"].items()])
    if figures:
        _figures(detector, config, records, pose_rows, out / "figures")
    return results


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        path.write_text("")
        return
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in rows[0], list(rows[0]).index(k)
                                                               if k in rows[0] else 0, k))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


def _figures(detector: EvaluatedDetector, config: EvalConfig, records: list[dict[str, Any]],
             pose_rows: list[dict[str, Any]], folder: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    datasets = {s: ds for s, ds, _ in _datasets(config, stack_rgb=detector.stack_rgb)}
    done: set[str] = set()
    for rec in records:
        if rec["scene"] in done:
            continue
        done.add(rec["scene"])
        ds = datasets[rec["source"]]
        index = next(i for i, (s, f) in enumerate(ds.index) if ds.scenes[s].name == rec["scene"]
                     and ds.scenes[s].frame_ids[f] == rec["frame0"])
        sample = ds[(index, 0)]
        p0, p1 = rec["pred"][0], rec["pred"][1]
        match_figure(pseudo_rgb(sample["image0"]), pseudo_rgb(sample["image1"]), p0["keypoints"], p1["keypoints"],
                     detector.match(p0, p1), homography=rec["H_01"],
                     name=f"{detector.name} planar", path=str(folder / f"planar_{rec['scene']}.png"))
        if "frame2" in rec:
            p2 = rec["pred"][2]
            match_figure(pseudo_rgb(sample["image0"]), pseudo_rgb(sample["image2"]), p0["keypoints"],
                         p2["keypoints"], detector.match(p0, p2),
                         pose=(rec["K0"], rec["K2"], rec["R_02"], rec["t_02"]), threshold=2.5,
                         name=f"{detector.name} real pair", path=str(folder / f"real_{rec['scene']}.png"))
    if pose_rows:
        errors = np.sort([r["error_deg"] for r in pose_rows])
        taus = np.linspace(0, 45, 91)
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(taus, [(errors <= t).mean() for t in taus])
        ax.set_xlabel("pose error threshold (deg)")
        ax.set_ylabel("fraction of pairs")
        ax.set_title(f"{detector.name}: relative pose success")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(folder / "pose_success.png", dpi=120)
        plt.close(fig)
