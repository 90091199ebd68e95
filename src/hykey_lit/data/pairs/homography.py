"""Random homographies, SuperPoint-style (docs/protocol.md, Training samples). The warps themselves live in
``hykey_lit.geometry``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from kornia.geometry.transform import get_perspective_transform

from ...geometry import warp_images, warp_points
from .randomness import truncated_normal

__all__ = ["WARP_PRESETS", "WarpPreset", "sample_homography", "warp_images", "warp_points"]


@dataclass(frozen=True)
class WarpPreset:
    scaling_amplitude: float
    perspective_amplitude_x: float
    perspective_amplitude_y: float
    patch_ratio: float
    max_angle: float
    n_scales: int = 5
    n_angles: int = 25


WARP_PRESETS = {
    # the released model's training, validation and evaluation warps
    "paper": WarpPreset(0.05, 0.01, 0.01, 0.8, math.pi / 6),
    # the post-paper harder preset
    "harder": WarpPreset(0.15, 0.05, 0.05, 0.7, math.pi / 3),
}


def _inside(points: np.ndarray) -> np.ndarray:
    """(N, 4, 2) -> (N,) all corners in [0, 1)."""
    return np.all((points >= 0) & (points < 1), axis=(1, 2))


def sample_homography(height: int, width: int, rng: np.random.Generator,
                      preset: str | WarpPreset = "paper") -> np.ndarray:
    """A random homography that keeps the warped patch inside the image.

    Args:
        height, width: image size in pixels.
        rng: the generator (see ``randomness.rng_for``).
        preset: ``"paper"``, ``"harder"`` or a ``WarpPreset``.

    Returns:
        (3, 3) float64 H mapping pixel (x, y) of the source image to the warped image: I1(H x) = I0(x).
    """
    p = WARP_PRESETS[preset] if isinstance(preset, str) else preset
    amp_scale = 1.0
    # retry with weaker perspective if the transform degenerates (docs/protocol.md, Training samples)
    for _ in range(20):
        h = _sample_once(height, width, rng, p, amp_scale)
        if h is not None:
            return h
        amp_scale *= 0.8
    raise RuntimeError("could not sample a non-degenerate homography")


def _sample_once(height: int, width: int, rng: np.random.Generator, p: WarpPreset,
                 amp_scale: float) -> np.ndarray | None:
    margin = (1 - p.patch_ratio) / 2
    corners = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])  # (x, y)
    patch = margin + corners * p.patch_ratio

    amp_x = min(p.perspective_amplitude_x, margin) * amp_scale
    amp_y = min(p.perspective_amplitude_y, margin) * amp_scale
    d_y = truncated_normal(rng, 0.0, amp_y / 2)
    d_left = truncated_normal(rng, 0.0, amp_x / 2)
    d_right = truncated_normal(rng, 0.0, amp_x / 2)
    patch = patch + np.array([[d_left, d_y], [d_left, -d_y], [d_right, d_y], [d_right, -d_y]])

    scales = np.concatenate([[1.0], truncated_normal(rng, 1.0, p.scaling_amplitude / 2, p.n_scales)])
    centre = patch.mean(axis=0, keepdims=True)
    scaled = (patch - centre)[None] * scales[:, None, None] + centre
    candidates = scaled[_inside(scaled)]
    patch = candidates[rng.integers(len(candidates))]

    t_min, t_max = patch.min(axis=0), (1 - patch).min(axis=0)
    patch = patch + np.array([rng.uniform(-t_min[0], t_max[0]), rng.uniform(-t_min[1], t_max[1])])

    angles = np.concatenate([[0.0], np.linspace(-p.max_angle, p.max_angle, p.n_angles)])
    centre = patch.mean(axis=0, keepdims=True)
    cos, sin = np.cos(angles), np.sin(angles)
    rot = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (A, 2, 2)
    rotated = np.einsum("aij,nj->ani", rot, patch - centre) + centre
    candidates = rotated[_inside(rotated)]
    patch = candidates[rng.integers(len(candidates))]

    size = np.array([width, height], dtype=np.float64)
    src = torch.from_numpy(corners * size).unsqueeze(0)
    dst = torch.from_numpy(patch * size).unsqueeze(0)
    warped_to_source = get_perspective_transform(src, dst)[0].numpy()  # H_s: warped -> source coordinates
    if not np.isfinite(warped_to_source).all() or abs(np.linalg.det(warped_to_source)) < 1e-12:
        return None
    h = np.linalg.inv(warped_to_source)
    # every pixel must map to a finite point (no vanishing line inside the image)
    grid = np.array([[0, 0, 1], [width - 1, 0, 1], [0, height - 1, 1], [width - 1, height - 1, 1]], float)
    if np.any(np.abs(grid @ h[2]) < 1e-6):
        return None
    return h / h[2, 2]
