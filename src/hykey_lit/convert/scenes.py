"""Users' cubes as hykey_lit scenes: the library of ``python -m hykey_lit.convert`` (``commands/convert.py``
says what it does): plan each input's scene, choose the gain, write the scenes atomically, then the splits and
band stats."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..atomic import atomic_path
from ..data.formats.bands import DARK_COUNTS, N_BANDS, RAW_P99_COUNTS, WAVELENGTHS_NM
from ..data.formats.calibration import CameraCalibration
from ..data.formats.checks import COUNT_MAX, SATURATED_WARNING, WAVELENGTH_FILE
from ..data.formats.errors import SceneError
from ..data.formats.writers import (
    SceneWriter,
    cube_to_raw_mosaic,
    quantise_counts,
    write_calibration_folder,
    write_split,
)
from ..progress import progress_bar
from .readers import SpectralCube, cube_inputs, parse_wavelengths, read_cube
from .resample import ResampleError, Values, band_matrix, is_camera_sampling, to_camera_bands

NOMINAL_EXPOSURE_US = 1000
_SAMPLE_PIXELS = 20_000


@dataclass
class Plan:
    name: str
    frames: list[Path]
    cube: SpectralCube  # the first frame, read for the plan
    values: Values
    bit_depth: int | None
    matrix: np.ndarray
    given: np.ndarray | None  # --wavelengths, if given: every frame is read with it, else with its own list


REFLECTANCE_MAX = 1.5  # reflectance is 0-1; specular highlights overshoot a little


def _values_of(cube: SpectralCube, choice: str) -> Values:
    if choice != "auto":
        return choice  # type: ignore[return-value]
    if cube.integer:
        return "counts"
    top = float(cube.data.max())
    if top > REFLECTANCE_MAX:  # floats are reflectance only in 0-1: counts or a radiance scale must be said
        whole = bool(np.all(np.mod(cube.data[..., :: max(1, cube.data.shape[-1] // 4)], 1) == 0))
        guess = "whole numbers, like counts" if whole else "not reflectance's 0-1"
        raise SceneError(cube.path, f"floating-point values up to {top:g} ({guess}): say what they are with "
                                    "--values counts (and --bit-depth) or --values reflectance (any scale: the gain "
                                    "is fitted)")
    return "reflectance"


def _check_bands(cube: SpectralCube, matrix: np.ndarray) -> None:
    """An input band that feeds the camera's bands but is zero in every pixel is a missing band, not a dark
    scene: refused, as ``open_scene`` refuses a constant camera band."""
    feeds = np.abs(matrix).sum(axis=0) > 0
    dead = np.flatnonzero(feeds & (cube.data.reshape(-1, cube.data.shape[-1]).max(axis=0) == 0))
    if dead.size:
        bands = ", ".join(f"{i} ({cube.wavelengths[i]:g} nm)" for i in dead[:4]) + (" ..." if dead.size > 4 else "")
        raise SceneError(cube.path, f"input band {bands} is zero in every pixel (a missing band?); the camera's "
                                    "bands are resampled from it")


def _bit_depth(cube: SpectralCube, given: int | None) -> int:
    top = float(cube.data.max())
    if given is not None:
        if top > 2 ** given - 1:
            raise SceneError(cube.path, f"values up to {top:g} do not fit --bit-depth {given}")
        return given
    return next(b for b in (8, 10, 12, 14, 16, 32) if top <= 2 ** b - 1)


def _camera_signal(plan: Plan, cube: SpectralCube) -> np.ndarray:
    data = cube.data.astype(np.float64)
    if plan.values == "counts":
        data = data * COUNT_MAX / (2 ** _bit_depth(cube, plan.bit_depth) - 1)
    return to_camera_bands(data, plan.matrix)


def _read(path: Path, args: argparse.Namespace, plan: Plan) -> SpectralCube:
    """A later frame of ``plan``'s scene, read with its own wavelength list (or --wavelengths) and checked
    against the first frame's."""
    first = plan.cube
    cube = read_cube(path, plan.given, args.key)
    if cube.data.shape != first.data.shape:
        raise SceneError(path, f"shape {cube.data.shape}, expected {first.data.shape} like {first.path.name}")
    if cube.wavelengths.shape != first.wavelengths.shape or not np.allclose(cube.wavelengths, first.wavelengths):
        at = (f"{len(cube.wavelengths)} bands" if cube.wavelengths.shape != first.wavelengths.shape else
              f"{cube.wavelengths[np.argmax(np.abs(cube.wavelengths - first.wavelengths))]:g} nm")
        raise SceneError(path, f"wavelengths differ from those of {first.path.name} ({at}): one sampling per scene")
    if cube.integer != first.integer:
        raise SceneError(path, f"{cube.data.dtype} values, {first.path.name} holds {first.data.dtype}: one kind of "
                               "value per scene")
    _check_bands(cube, plan.matrix)
    return cube


def plan_scenes(args: argparse.Namespace) -> list[Plan]:
    wavelengths = parse_wavelengths(args.wavelengths) if args.wavelengths else None
    if args.scene and len(args.inputs) != 1:
        raise ValueError("--scene names one scene: give one input (a file or a folder of cubes)")
    plans, names = [], set()
    for given in args.inputs:
        path = Path(given)
        frames = cube_inputs(path)
        cube = read_cube(frames[0], wavelengths, args.key)
        name = args.scene or (path.stem if path.is_file() else path.name)
        if name in names:
            raise SceneError(path, f"two inputs would both become scene {name!r}: rename one")
        names.add(name)
        values = _values_of(cube, args.values)
        try:
            matrix = band_matrix(cube.wavelengths, values, args.illuminant)
        except ResampleError as exc:
            raise SceneError(cube.path, str(exc)) from exc
        # one bit depth per scene (inferred from its first frame unless given): later frames are checked against
        # it, so a dim frame of a 12-bit video is not scaled as if it were 10-bit
        depth = _bit_depth(cube, args.bit_depth) if values == "counts" else None
        _check_bands(cube, matrix)
        plans.append(Plan(name, frames, cube, values, depth, matrix, wavelengths))
    return plans


def auto_gain(plans: list[Plan], args: argparse.Namespace) -> float:
    """Reflectance to counts: the mean of the bands' 99th percentiles lands on the real camera's (less dark)."""
    rng = np.random.default_rng(0)
    samples = []
    for plan in plans:
        if plan.values != "reflectance":
            continue
        for path in plan.frames:
            signal = _camera_signal(plan, _read(path, args, plan)).reshape(-1, N_BANDS)
            samples.append(signal[rng.choice(len(signal), min(_SAMPLE_PIXELS, len(signal)), replace=False)])
    if not samples:
        return 1.0
    p99 = np.percentile(np.concatenate(samples), 99, axis=0)
    if p99.mean() <= 0:
        raise SceneError(plans[0].cube.path, "the cubes are black in every camera band")
    return float(np.mean(RAW_P99_COUNTS - DARK_COUNTS) / p99.mean())


def describe(plans: list[Plan], gain: float | None, args: argparse.Namespace) -> str:
    lines = []
    for p in plans:
        wl = p.cube.wavelengths
        route = ("the camera's bands (no resampling)" if is_camera_sampling(wl)
                 else f"resampled from {len(wl)} bands, {wl[0]:g}-{wl[-1]:g} nm")
        scale = (f"counts, {_bit_depth(p.cube, p.bit_depth)}-bit -> 10-bit" if p.values == "counts"
                 else f"reflectance under {args.illuminant}, x {gain:.4g} + {DARK_COUNTS:g} counts")
        kind = "robotic (mosaics, poses)" if args.poses else "in-vivo (H x W x 16 cubes)"
        lines.append(f"{p.name}: {len(p.frames)} frame(s) of {p.cube.data.shape[0]}x{p.cube.data.shape[1]} from "
                     f"{p.cube.kind}; {route}; {scale}; -> {Path(args.out) / p.name} [{kind}]")
    lines.append(f"splits: {', '.join(p.name for p in plans)} -> {Path(args.out) / 'splits' / args.split}.yaml; "
                 f"band stats -> {Path(args.out) / 'band_stats.npz'}")
    return "\n".join(lines)


def _intrinsics(text: str) -> np.ndarray:
    try:
        fx, fy, cx, cy = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise ValueError(f"--intrinsics {text!r}: expected fx,fy,cx,cy in the cube's pixels") from exc
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])


def write_scenes(plans: list[Plan], gain: float, args: argparse.Namespace) -> list[Path]:
    from ..data.formats.poses import read_poses

    out = Path(args.out)
    poses = read_poses(args.poses) if args.poses else None
    if poses is not None:
        write_calibration_folder(out, CameraCalibration(camera_matrix=_intrinsics(args.intrinsics)))
    written = []
    total = sum(len(p.frames) for p in plans)
    with progress_bar(total=total, desc="convert", unit="frame", disable=not args.progress) as bar:
        for plan in plans:
            scene = out / plan.name
            if scene.exists() and not args.overwrite:
                raise SceneError(scene, "exists already (--overwrite replaces it)")
            if poses is not None and len(poses) < len(plan.frames):
                raise SceneError(Path(args.poses), f"{len(poses)} poses for {len(plan.frames)} frames")
            with atomic_path(scene) as partial:  # a conversion refused half way leaves no scene that looks whole
                _write_scene(plan, partial, gain, args, poses, bar)
            written.append(scene)
    return written


def _write_scene(plan: Plan, scene: Path, gain: float, args: argparse.Namespace,
                 poses: dict[int, np.ndarray] | None, bar: tqdm) -> None:
    writer = SceneWriter(scene)
    saturated = 0.0
    for i, path in enumerate(plan.frames):
        signal = _camera_signal(plan, _read(path, args, plan))
        counts = signal if plan.values == "counts" else DARK_COUNTS + gain * signal
        saturated += float((counts >= COUNT_MAX).mean()) / len(plan.frames)
        frame = quantise_counts(counts)
        if poses is None:
            writer.add_frame(i, frame)
        else:
            pose_id = sorted(poses)[i]
            writer.add_frame(i, cube_to_raw_mosaic(np.moveaxis(frame, -1, 0).astype(np.float32)),
                             exposure_us=NOMINAL_EXPOSURE_US, pose=poses[pose_id])
        bar.update()
    white = dark = None
    if poses is not None:  # references at the frames' exposure: a perfect white tile, a capped lens
        h, w = plan.cube.data.shape[:2]
        level = plan.matrix.sum(axis=1) * (gain if plan.values == "reflectance" else 1.0) + DARK_COUNTS
        white = cube_to_raw_mosaic(np.broadcast_to(level[:, None, None], (N_BANDS, h, w)).astype(np.float32))
        dark = cube_to_raw_mosaic(np.full((N_BANDS, h, w), DARK_COUNTS, np.float32))
    writer.finish(white=white, dark=dark, reference_exposure_us=NOMINAL_EXPOSURE_US)
    (scene / WAVELENGTH_FILE).write_text("\n".join(f"{v:.3f}" for v in WAVELENGTHS_NM) + "\n")
    if saturated > SATURATED_WARNING:
        print(f"warning: {scene.name.split('.partial')[0].lstrip('.')}: {100 * saturated:.1f}% of the values "
              f"saturate at {COUNT_MAX} counts (lower --gain, or give --bit-depth)", file=sys.stderr)


def write_splits_and_stats(out: Path, names: list[str], split: str, progress: bool) -> Path:
    from ..data.formats.normalisation import save_band_stats
    from ..data.formats.scene import discover_scenes, open_scene
    from ..data.formats.splits import SPLITS, read_split
    from ..data.stats import compute_band_stats

    for name in SPLITS:
        path = out / "splits" / f"{name}.yaml"
        existing = read_split(path) if path.exists() else []
        if name == split:
            write_split(path, sorted(set(existing) | set(names)))
        elif not path.exists():
            write_split(path, [])
        elif set(existing) & set(names):
            raise SceneError(path, f"lists {sorted(set(existing) & set(names))}, now converted into {split}")
    scenes = [open_scene(p, check_values=False) for p in discover_scenes(out)]
    stats = compute_band_stats(scenes, progress=progress)
    stats_path = out / "band_stats.npz"
    save_band_stats(stats_path, raw=stats, meta={"percentiles": [1, 99], "scenes": [s.name for s in scenes],
                                                 "from": "python -m hykey_lit.convert"})
    return stats_path
