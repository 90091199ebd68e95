"""Keypoints tracked frame to frame through a scene, with their survival and, where the scene has depth and
poses, their drift from the true reprojection: the library of ``python -m hykey_lit.track`` (whose help,
``commands/track.py``, describes the outputs)."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..config_checks import ConfigError
from ..geometry.camera import project_with_depth
from .detectors import EvaluatedDetector

SURVIVAL_AGES = (1, 2, 5, 10, 20)


@dataclass
class Track:
    start: int  # the frame (index into the tracked frames) of its first point
    points: list[np.ndarray] = field(default_factory=list)  # one (2,) per frame from ``start`` on
    drift: list[float] = field(default_factory=list)  # px per frame (NaN where the truth is unknown)

    @property
    def length(self) -> int:
        return len(self.points)


def chain_tracks(keypoints: Sequence[np.ndarray], matches: Sequence[np.ndarray]) -> list[Track]:
    """Tracks from per-frame keypoints (N_f, 2) and the matches (M, 2) between frames f and f + 1 (indices into
    their keypoints). A point of frame f + 1 that continues no track starts one."""
    tracks: list[Track] = []
    owner: dict[int, int] = {}  # keypoint index in the current frame -> track
    for i, point in enumerate(keypoints[0] if len(keypoints) else []):
        owner[i] = len(tracks)
        tracks.append(Track(0, [np.asarray(point, np.float64)]))
    for f, pairs in enumerate(matches, start=1):
        following: dict[int, int] = {}
        for i, j in np.asarray(pairs, dtype=np.int64).reshape(-1, 2):
            if int(i) in owner:
                track = tracks[owner[int(i)]]
                track.points.append(np.asarray(keypoints[f][j], np.float64))
                following[int(j)] = owner[int(i)]
        for j, point in enumerate(keypoints[f]):
            if j not in following:
                following[j] = len(tracks)
                tracks.append(Track(f, [np.asarray(point, np.float64)]))
        owner = following
    return tracks


def survival(tracks: Sequence[Track], ages: Sequence[int], frames: int) -> dict[int, float]:
    """The share of tracks still alive ``n`` frames after their start, among the tracks that started early enough
    to be followed that long (a track of the last frames cannot live 10 more)."""
    out = {}
    for n in ages:
        eligible = [t for t in tracks if t.start + n < frames]
        out[n] = float(np.mean([t.length > n for t in eligible])) if eligible else float("nan")
    return out


def add_drift(tracks: Sequence[Track], depth: Sequence[np.ndarray], k: np.ndarray,
              relative: Callable[[int, int], tuple[np.ndarray, np.ndarray]]) -> None:
    """Each track's drift per frame: |point_f - reprojection of its first point into f| (NaN where the first
    point has no depth). ``relative(a, b)`` gives (R, t) from frame a's camera to frame b's."""
    for track in tracks:
        first = track.points[0][None]
        track.drift = [0.0]
        for age in range(1, track.length):
            r, t = relative(track.start, track.start + age)
            truth, z, known = project_with_depth(first, depth[track.start], k, k, r, t)
            ok = bool(known[0]) and z[0] > 0
            track.drift.append(float(np.linalg.norm(track.points[age] - truth[0])) if ok else float("nan"))


def median_drift(tracks: Sequence[Track], ages: Sequence[int]) -> dict[int, float]:
    out = {}
    for n in ages:
        values = [t.drift[n] for t in tracks if t.length > n and len(t.drift) > n and np.isfinite(t.drift[n])]
        out[n] = float(np.median(values)) if values else float("nan")
    return out


def _write_csv(path: Path, tracks: Sequence[Track], frame_ids: Sequence[int]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["track", "frame", "age", "x", "y", "drift_px"])
        for n, track in enumerate(tracks):
            for age, point in enumerate(track.points):
                drift = track.drift[age] if age < len(track.drift) else float("nan")
                writer.writerow([n, frame_ids[track.start + age], age, f"{point[0]:.3f}", f"{point[1]:.3f}",
                                 "" if not np.isfinite(drift) else f"{drift:.3f}"])


def _write_gif(path: Path, images: Sequence[np.ndarray], tracks: Sequence[Track], fps: float, tail: int = 8,
               min_length: int = 3) -> None:
    """The frames, enlarged to about 512 px, with each live track of at least ``min_length`` frames drawn as its
    last ``tail`` positions and its point, a colour per track (PIL: no video codec needed)."""
    from PIL import Image, ImageDraw

    palette = (np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
                         [145, 30, 180], [70, 240, 240], [240, 50, 230]]))
    h, w = images[0].shape[:2]
    scale = max(1, 512 // max(h, w))
    frames = []
    for f, image in enumerate(images):
        canvas = Image.fromarray(image).convert("RGB").resize((w * scale, h * scale), Image.NEAREST)
        draw = ImageDraw.Draw(canvas)
        for n, track in enumerate(tracks):
            age = f - track.start
            if not 0 <= age < track.length or track.length < min_length:
                continue
            colour = tuple(int(c) for c in palette[n % len(palette)])
            path_points = [tuple((p + 0.5) * scale) for p in track.points[max(0, age - tail): age + 1]]
            if len(path_points) > 1:
                draw.line(path_points, fill=colour, width=max(1, scale // 2))
            x, y = path_points[-1]
            r = max(1.5, scale * 0.6)
            draw.ellipse([x - r, y - r, x + r, y + r], fill=colour)
        frames.append(canvas)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)


def _plot(path: Path, curves: dict[str, dict[int, float]], ylabel: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for label, values in curves.items():
        ages = sorted(a for a, v in values.items() if np.isfinite(v))
        ax.plot(ages, [values[a] for a in ages], marker="o", label=label)
    ax.set_xlabel("frames since the track started")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _finite(values: dict[int, float]) -> dict[str, float | None]:
    """JSON-ready: None (null) where a value is undefined (no track old enough)."""
    return {str(n): v if np.isfinite(v) else None for n, v in values.items()}


def track_scene(detector: EvaluatedDetector, scene_dir: str | Path, out: str | Path, frames: int | None = None,
                step: int = 1, fps: float = 8.0, video: bool = True, progress: bool = True) -> dict[str, Any]:
    """Track through ``scene_dir`` (every ``step``-th frame, the first ``frames`` of them) and write the outputs
    to ``out``; returns the summary."""
    from ..data import open_scene
    from ..progress import progress_bar
    from ..viz import pseudo_rgb

    stats = detector.band_stats
    scene = open_scene(scene_dir, check_values=False, band_stats=stats)
    indices = list(range(0, len(scene), step))[:frames]
    if len(indices) < 2:
        raise ConfigError(f"--frames/--step: {scene.name} gives {len(indices)} frame(s) to track; at least 2 are "
                          "needed")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keypoints, found_all, images = [], [], []
    stack, rgb = detector.stack_rgb, detector.modality == "rgb"
    for i in progress_bar(indices, desc=f"track {scene.name}", unit="frame", disable=not progress):
        cube = scene.cube(i)
        view = scene.rgb(i) if rgb else (torch.cat([cube, scene.rgb(i)]) if stack else cube)
        (found,) = detector.detect([view])
        keypoints.append(found.keypoints)
        found_all.append(found)
        images.append(pseudo_rgb(cube))
    matches = [detector.match(found_all[f], found_all[f + 1]) for f in range(len(indices) - 1)]
    tracks = chain_tracks(keypoints, matches)
    ground_truth = scene.has_depth and scene.has_poses and scene.K is not None
    if ground_truth:
        depth = [scene.depth(i) for i in indices]
        add_drift(tracks, depth, scene.K, lambda a, b: scene.relative_pose(indices[a], indices[b]))
    else:
        print(f"notice: {scene.name} has no depth and poses: tracks without drift")
    frame_ids = [scene.frame_ids[i] for i in indices]
    _write_csv(out / "tracks.csv", tracks, frame_ids)
    alive = survival(tracks, SURVIVAL_AGES, len(indices))
    name = detector.name
    _plot(out / "survival.png", {name: alive}, "share of tracks alive", f"{scene.name}: track survival")
    summary: dict[str, Any] = {
        "detector": name, "scene": scene.name, "frames": len(indices), "step": step, "tracks": len(tracks),
        "tracks_of_2_frames_or_more": sum(t.length >= 2 for t in tracks),
        "mean_length_frames": float(np.mean([t.length for t in tracks])) if tracks else 0.0,
        "survival": _finite(alive),
    }
    if ground_truth:
        drift = median_drift(tracks, SURVIVAL_AGES)
        summary["median_drift_px"] = _finite(drift)
        _plot(out / "drift.png", {name: drift}, "median drift (px)", f"{scene.name}: drift from the truth")
    if video:
        _write_gif(out / "tracks.gif", images, tracks, fps)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary
