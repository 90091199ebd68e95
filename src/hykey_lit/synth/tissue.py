"""Spatially varying tissue composition on the surface, and its spectral appearance as textures.

Maps over the world (x, y) plane: blood volume fraction, oxygen saturation, fat, water, bilirubin, with
vessel trees (curvilinear, branching, oxygenation unlike the background) and patches that differ mainly in
oxygen saturation while their luminance is held constant (texture that RGB barely sees and 16 bands do).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from ..spectra import (
    absorption,
    band_integrals,
    diffuse_reflectance,
    load_tables,
    reduced_scattering,
    xyz_integrals,
)
from .surface import Surface

# Class labels written to ``labels/`` for the realism report.
BACKGROUND, PARENCHYMA, VESSEL, OXY_PATCH = 0, 1, 2, 3
CLASS_NAMES = {BACKGROUND: "background fat", PARENCHYMA: "parenchyma", VESSEL: "vessel", OXY_PATCH: "oxygen patch"}

_ORGAN_BASE = {  # blood fraction, saturation, fat, water, bilirubin (mol/L), scattering class
    "kidney": (0.05, 0.78, 0.03, 0.75, 0.0, "muscle"),
    "liver": (0.14, 0.70, 0.05, 0.72, 3e-5, "background"),
    "colon": (0.03, 0.80, 0.08, 0.75, 0.0, "background"),
}


@dataclass
class TissueTextures:
    """Textures over [-extent, extent]^2: ``composition`` (5, R, R), ``labels`` (R, R) uint8."""

    composition: np.ndarray
    labels: np.ndarray
    scattering_class: str
    extent: float

    def appearance(self, illuminant: str, chunk: int = 32768) -> tuple[torch.Tensor, np.ndarray]:
        """Per-texel diffuse band signals and XYZ under ``illuminant``: (1, 19, R, R) float32 texture, and the
        reflectance spectra of each class's mean composition (for the report)."""
        light = load_tables().illuminants[illuminant]
        comp = self.composition.reshape(5, -1).T
        out = np.empty((comp.shape[0], 19), dtype=np.float32)
        for start in range(0, comp.shape[0], chunk):
            c = comp[start : start + chunk]
            refl = reflectance_spectra(c, self.scattering_class)
            out[start : start + chunk, :16] = band_integrals(refl, light)
            out[start : start + chunk, 16:] = xyz_integrals(refl, light)
        r = self.composition.shape[-1]
        return torch.from_numpy(out.T.reshape(1, 19, r, r).copy()), light


def reflectance_spectra(composition: np.ndarray, scattering_class: str) -> np.ndarray:
    """(N, 5) [blood, saturation, fat, water, bilirubin] -> (N, L) diffuse reflectance."""
    b, s, f, w, c = composition.T
    return diffuse_reflectance(absorption(b, s, w, f, c), reduced_scattering(f, b, scattering_class))


# Generator v3: 6 mm and 2.3 mm mottling of the blood content (noise cells across the 32 cm texture), the fine
# texture of real parenchyma and fat that gives a detector something to hold on to between vessels.
MOTTLE_SCALES = (56, 140)
MOTTLE = 1.0  # standard deviation of log blood content from the mottling


def _smooth_noise(rng: np.random.Generator, size: int, scales: tuple[int, ...] = (4, 9, 22)) -> np.ndarray:
    """Zero-mean, unit-ish noise with structure at several scales."""
    total = np.zeros((size, size))
    for i, cells in enumerate(scales):
        coarse = torch.from_numpy(rng.standard_normal((1, 1, cells, cells)))
        total += F.interpolate(coarse, size=(size, size), mode="bicubic", align_corners=True)[0, 0].numpy() / (i + 1)
    return total / np.std(total)


def _vessel_trees(rng: np.random.Generator, size: int, extent: float, surface: Surface, n_trees: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Branching random-walk vessels stamped as discs: coverage (R, R) in [0, 1] and saturation (R, R)."""
    coverage = np.zeros((size, size))
    saturation = np.zeros((size, size))
    yy, xx = np.mgrid[0:size, 0:size]
    texel = 2 * extent / (size - 1)
    for _ in range(n_trees):
        sat = rng.choice([0.97, 0.55])  # artery or vein
        angle = rng.uniform(0, 2 * np.pi)
        r0 = rng.uniform(0.2, 0.6)
        start = np.array(surface.centre) + r0 * np.array(surface.axes) * [np.cos(angle), np.sin(angle)]
        stack = [(start, rng.uniform(0, 2 * np.pi), rng.uniform(0.8e-3, 1.6e-3), 0)]
        while stack:
            pos, heading, radius, depth = stack.pop()
            for _step in range(int(rng.integers(25, 60))):
                heading += rng.normal(0, 0.18)
                pos = pos + 1.2e-3 * np.array([np.cos(heading), np.sin(heading)])
                if np.abs(pos).max() > extent:
                    break
                cx, cy = (pos + extent) / texel
                rad = radius / texel + 0.5
                x0, x1 = int(max(cx - rad - 1, 0)), int(min(cx + rad + 2, size))
                y0, y1 = int(max(cy - rad - 1, 0)), int(min(cy + rad + 2, size))
                if x0 >= x1 or y0 >= y1:
                    continue
                d = np.hypot(xx[y0:y1, x0:x1] - cx, yy[y0:y1, x0:x1] - cy)
                disc = np.clip(rad - d, 0, 1)
                coverage[y0:y1, x0:x1] = np.maximum(coverage[y0:y1, x0:x1], disc)
                saturation[y0:y1, x0:x1] = np.where(disc > 0, sat, saturation[y0:y1, x0:x1])
                if depth < 3 and rng.uniform() < 0.04:
                    stack.append((pos.copy(), heading + rng.choice([-1, 1]) * rng.uniform(0.4, 0.9),
                                  radius * 0.7, depth + 1))
                radius *= 0.995
    return coverage, saturation


def _luminance(composition: np.ndarray, scattering_class: str) -> np.ndarray:
    light = load_tables().illuminants["cie_led_b4"]
    return xyz_integrals(reflectance_spectra(composition, scattering_class), light)[:, 1]


def _isoluminant_blood(base: np.ndarray, saturation: float, scattering_class: str) -> float:
    """Blood fraction that gives ``base`` composition's luminance at another saturation (bisection)."""
    target = _luminance(base[None], scattering_class)[0]
    lo, hi = 1e-4, 0.6
    for _ in range(30):
        mid = (lo + hi) / 2
        trial = base.copy()
        trial[0], trial[1] = mid, saturation
        if _luminance(trial[None], scattering_class)[0] > target:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def make_textures(surface: Surface, rng: np.random.Generator, size: int = 512, extent: float = 0.16
                  ) -> TissueTextures:
    """Composition maps for one organ and its surroundings."""
    axis = torch.linspace(-extent, extent, size, dtype=torch.float64)
    yy, xx = torch.meshgrid(axis, axis, indexing="ij")
    organ = surface.organ_mask(xx, yy).numpy()
    b0, s0, f0, w0, c0, scattering_class = _ORGAN_BASE[surface.kind]
    n1, n2, n3 = (_smooth_noise(rng, size) for _ in range(3))
    mottle = MOTTLE * _smooth_noise(rng, size, MOTTLE_SCALES) if MOTTLE else 0.0
    blood = organ * b0 * np.exp(0.25 * n1 + mottle) + (1 - organ) * 0.012 * np.exp(0.3 * n2 + mottle)
    sat = np.clip(organ * (s0 + 0.06 * n2) + (1 - organ) * (0.8 + 0.05 * n3), 0.05, 0.99)
    fat = np.clip(organ * f0 + (1 - organ) * (0.55 + 0.12 * n3), 0, 0.9)
    water = organ * w0 + (1 - organ) * 0.25
    bili = organ * c0 * np.exp(0.2 * n1)
    labels = np.where(organ > 0.5, PARENCHYMA, BACKGROUND).astype(np.uint8)

    # Oxygenation patches on the organ: saturation shifted by +-0.3, blood adjusted to keep the luminance.
    for _ in range(int(rng.integers(3, 6))):
        angle, r = rng.uniform(0, 2 * np.pi), rng.uniform(0, 0.6)
        cx, cy = np.array(surface.centre) + r * np.array(surface.axes) * [np.cos(angle), np.sin(angle)]
        radius = rng.uniform(0.006, 0.014)
        d = np.hypot(xx.numpy() - cx, yy.numpy() - cy)
        weight = np.clip((radius - d) / (0.25 * radius), 0, 1) * (organ > 0.5)
        if weight.sum() < 4:
            continue
        base = np.array([b0, s0, f0, w0, c0])
        target_s = np.clip(s0 + rng.choice([-0.3, 0.2]), 0.05, 0.99)
        b1 = _isoluminant_blood(base, target_s, scattering_class)
        blood = blood * (1 - weight + weight * b1 / b0)
        sat = sat * (1 - weight) + weight * target_s
        labels[weight > 0.5] = OXY_PATCH

    vessels, vessel_sat = _vessel_trees(rng, size, extent, surface, n_trees=int(rng.integers(4, 8)))
    blood = blood * (1 - vessels) + vessels * 0.45
    sat = sat * (1 - vessels) + vessels * vessel_sat
    labels[vessels > 0.5] = VESSEL
    composition = np.stack([blood, sat, fat, water, bili]).astype(np.float64)
    return TissueTextures(composition, labels, scattering_class, extent)
