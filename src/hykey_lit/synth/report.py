"""Realism report of a synthetic dataset: ``python -m hykey_lit.synth --report DIR``.

Prints per-band raw percentiles against the real camera's stats, the mean spectral angle between tissue
classes, RGB (the RGB camera's registered frames) versus 16-band contrast of the iso-luminant oxygenation
patches, the fraction of saturated pixels, and writes a PNG sheet of RGB frames, band images and depth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..data.formats.bands import WAVELENGTHS_NM
from ..data.formats.scene import Scene, discover_scenes, open_scene
from .generate import REAL_RAW_HI
from .tissue import CLASS_NAMES, OXY_PATCH, PARENCHYMA

REAL_RAW_LO = np.array([11, 11, 11, 11, 10, 11, 11, 11, 11, 11, 11, 11, 11, 11, 12, 13.0])


def _frames(scene: Scene, count: int) -> list[int]:
    return sorted(set(np.linspace(0, len(scene) - 1, count).round().astype(int).tolist()))


def _ring(mask: np.ndarray, width: int = 3) -> np.ndarray:
    grown = F.max_pool2d(torch.from_numpy(mask.astype(np.float32))[None, None], 2 * width + 1, 1, width)[0, 0]
    return grown.numpy().astype(bool) & ~mask


def _contrast(image: np.ndarray, inside: np.ndarray, around: np.ndarray) -> float:
    """||mean inside - mean around|| / ||mean around|| over channels of a (C, H, W) image."""
    a, b = image[:, inside].mean(axis=1), image[:, around].mean(axis=1)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-9))


def spectral_angle(a: np.ndarray, b: np.ndarray) -> float:
    cos = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))))


def report(root: str | Path, frames_per_scene: int = 4, out: str | Path | None = None) -> dict[str, float]:
    """Compute and print the report for every dataset root under ``root`` (or ``root`` itself)."""
    root = Path(root)
    roots = [p for p in (root / "robotic", root / "invivo") if p.is_dir()] or [root]
    raws, saturated, total = [], 0, 0
    class_spectra: dict[int, list[np.ndarray]] = {}
    rgb_contrast, hsi_contrast = [], []
    sheet_rows = []
    for dataset in roots:
        for path in discover_scenes(dataset):
            scene = open_scene(path, check_values=False)
            for i in _frames(scene, frames_per_scene):
                raw = scene.raw_cube(i).numpy()
                mosaic = np.load(scene.frame_path(i), allow_pickle=False)
                saturated += int((mosaic >= 1023).sum())
                total += mosaic.size
                raws.append(raw.reshape(16, -1)[:, ::7])
                labels_file = path / "labels" / f"{scene.frame_ids[i]:08d}.npy"
                if labels_file.exists():
                    labels = np.load(labels_file, allow_pickle=False)
                    seen = scene.depth(i) > 0 if scene.has_depth else np.ones(labels.shape, bool)
                    for cls in np.unique(labels[seen]):
                        sel = (labels == cls) & seen
                        if sel.sum() > 20:
                            class_spectra.setdefault(int(cls), []).append(raw[:, sel].mean(axis=1))
                    patch = (labels == OXY_PATCH) & seen
                    ring = _ring(patch) & (labels == PARENCHYMA) & seen
                    if patch.sum() > 10 and ring.sum() > 10 and scene.has_rgb:  # the RGB camera, registered
                        rgb_contrast.append(_contrast(scene.rgb(i).numpy().astype(np.float64), patch, ring))
                        hsi_contrast.append(_contrast(raw, patch, ring))
                if len(sheet_rows) < 6 and i == 0:
                    sheet_rows.append((scene, i))
    pixels = np.concatenate(raws, axis=1)
    p1, p99 = np.percentile(pixels, 1, axis=1), np.percentile(pixels, 99, axis=1)
    print(f"{'band':>4} {'nm':>6} {'p1':>6} {'real p1':>8} {'p99':>6} {'real p99':>9}")
    for b in range(16):
        print(f"{b:>4} {WAVELENGTHS_NM[b]:6.1f} {p1[b]:6.0f} {REAL_RAW_LO[b]:8.0f} {p99[b]:6.0f} {REAL_RAW_HI[b]:9.0f}")
    means = {c: np.mean(v, axis=0) for c, v in class_spectra.items()}
    angles = [spectral_angle(means[a], means[b]) for a in means for b in means if a < b]
    for a in means:
        for b in means:
            if a < b:
                angle = spectral_angle(means[a], means[b])
                print(f"spectral angle {CLASS_NAMES[a]} vs {CLASS_NAMES[b]}: {angle:.2f} deg")
    result = {
        "p99_ratio_mean": float(np.mean(p99 / REAL_RAW_HI)),
        "mean_spectral_angle_deg": float(np.mean(angles)) if angles else float("nan"),
        "oxy_patch_contrast_rgb": float(np.mean(rgb_contrast)) if rgb_contrast else float("nan"),
        "oxy_patch_contrast_16band": float(np.mean(hsi_contrast)) if hsi_contrast else float("nan"),
        "saturated_fraction": saturated / max(total, 1),
    }
    print(f"mean spectral angle between tissue classes: {result['mean_spectral_angle_deg']:.2f} deg")
    print(f"oxygenation patches, local contrast: RGB {result['oxy_patch_contrast_rgb']:.4f}  "
          f"16-band {result['oxy_patch_contrast_16band']:.4f}")
    print(f"saturated pixels: {100 * result['saturated_fraction']:.3f} %")
    sheet = Path(out) if out is not None else root / "synth_report.png"
    _sheet(sheet_rows, sheet)
    print(f"sheet: {sheet}")
    return result


def _sheet(rows: list[tuple[Scene, int]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not rows:
        return
    fig, axes = plt.subplots(len(rows), 5, figsize=(15, 2.4 * len(rows)), squeeze=False)
    for r, (scene, i) in enumerate(rows):
        cube = scene.cube(i).numpy()
        rgb = scene.rgb(i).numpy().transpose(1, 2, 0) if scene.has_rgb else cube[[15, 8, 0]].transpose(1, 2, 0)
        panels = [rgb,
                  cube[0], cube[8], cube[15], scene.depth(i) if scene.has_depth else np.zeros(cube.shape[1:])]
        titles = ["RGB camera (registered)", f"band 0 ({WAVELENGTHS_NM[0]:.0f} nm)",
                  f"band 8 ({WAVELENGTHS_NM[8]:.0f} nm)", f"band 15 ({WAVELENGTHS_NM[15]:.0f} nm)", "depth (m)"]
        for c, (panel, title) in enumerate(zip(panels, titles)):
            ax = axes[r, c]
            im = ax.imshow(panel, cmap="gray" if 1 <= c <= 3 else "viridis")
            ax.set_title(f"{scene.name[:18]} {title}" if c == 0 else title, fontsize=8)
            ax.axis("off")
            if c == 4:
                fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
