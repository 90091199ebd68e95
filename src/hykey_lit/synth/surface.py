"""Organ-like surfaces as height fields z = h(x, y) in metres (world: robot base frame, z up), and ray casting.

A height field is enough for what a laparoscope sees of an organ lying on a table or in the abdomen, makes
ray casting a 1-D root search per pixel, and gives exact depth for ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor


@dataclass
class Surface:
    """An organ (kidney- or liver-like dome) on an undulating background, with folds and small bumps.

    ``breathing`` > 0 makes the surface move non-rigidly with time (in-vivo scenes only).
    """

    kind: str
    centre: tuple[float, float]
    axes: tuple[float, float]
    height: float
    angle: float
    bumps: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # x, y, amplitude, sigma
    folds: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))  # amp, k, angle, phase, x, y, radius
    waves: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # background: amplitude, kx, ky, phase
    breathing: float = 0.0
    breathing_period: float = 40.0  # frames

    @staticmethod
    def random(kind: str, rng: np.random.Generator, breathing: float = 0.0) -> Surface:
        if kind == "kidney":
            axes, height = (rng.uniform(0.045, 0.06), rng.uniform(0.028, 0.036)), rng.uniform(0.022, 0.03)
        elif kind == "liver":
            axes, height = (rng.uniform(0.08, 0.1), rng.uniform(0.06, 0.075)), rng.uniform(0.025, 0.035)
        elif kind == "colon":
            axes, height = (rng.uniform(0.09, 0.11), rng.uniform(0.05, 0.07)), rng.uniform(0.01, 0.018)
        else:
            raise ValueError(f"unknown organ kind {kind!r}")
        n_bumps = int(rng.integers(25, 45))
        bumps = np.stack([rng.uniform(-0.1, 0.1, n_bumps), rng.uniform(-0.1, 0.1, n_bumps),
                          rng.uniform(-1.5e-3, 2.5e-3, n_bumps), rng.uniform(2e-3, 7e-3, n_bumps)], axis=1)
        n_folds = 6 if kind == "colon" else 3
        folds = np.stack([rng.uniform(3e-4, 8e-4 if kind != "colon" else 2e-3, n_folds),
                          2 * np.pi / rng.uniform(0.008, 0.02, n_folds), rng.uniform(0, np.pi, n_folds),
                          rng.uniform(0, 2 * np.pi, n_folds), rng.uniform(-0.08, 0.08, n_folds),
                          rng.uniform(-0.08, 0.08, n_folds), rng.uniform(0.01, 0.025, n_folds)], axis=1)
        directions = rng.uniform(0, 2 * np.pi, 6)
        wavenumbers = 2 * np.pi / rng.uniform(0.03, 0.09, 6)
        waves = np.stack([rng.uniform(5e-4, 2e-3, 6), wavenumbers * np.cos(directions),
                          wavenumbers * np.sin(directions), rng.uniform(0, 2 * np.pi, 6)], axis=1)
        return Surface(kind, (rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01)), axes, height,
                       rng.uniform(0, np.pi), bumps, folds, waves=waves, breathing=breathing)

    @property
    def z_range(self) -> tuple[float, float]:
        bump = float(np.abs(self.bumps[:, 2]).sum()) if len(self.bumps) else 0.0
        fold = float(self.folds[:, 0].sum()) if len(self.folds) else 0.0
        slack = min(bump, 0.01) + fold + 0.004
        return -slack - 0.004, (self.height * (1 + self.breathing)) + slack + 0.004

    def organ_coordinates(self, x: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
        c, s = np.cos(self.angle), np.sin(self.angle)
        dx, dy = x - self.centre[0], y - self.centre[1]
        return (c * dx + s * dy) / self.axes[0], (-s * dx + c * dy) / self.axes[1]

    def organ_mask(self, x: Tensor, y: Tensor) -> Tensor:
        """1 on the organ, 0 on the background, smooth at the rim."""
        u, v = self.organ_coordinates(x, y)
        r2 = u * u + v * v
        return torch.clamp((1 - r2) / 0.08, 0, 1)

    def __call__(self, x: Tensor, y: Tensor, frame: float = 0.0) -> Tensor:
        """Height (metres) at world (x, y) and time ``frame``."""
        if self.breathing:
            phase = 2 * np.pi * frame / self.breathing_period
            x = x + 0.002 * np.sin(phase)
            scale = 1 + self.breathing * np.sin(phase)
        else:
            scale = 1.0
        u, v = self.organ_coordinates(x, y)
        r2 = u * u + v * v
        power = 2.5 if self.kind == "liver" else 2.0
        dome = self.height * torch.clamp(1 - r2.pow(power / 2), min=0).pow(0.6)
        if self.kind == "kidney":  # the hilum: a notch on one long side
            dome = dome * (1 - 0.5 * torch.exp(-((u - 0.0) ** 2 / 0.05 + (v + 0.95) ** 2 / 0.08)))
        z = dome * scale
        for amp, kx, ky, phi in self.waves:  # gentle, aperiodic undulation of the surroundings
            z = z + amp * torch.sin(kx * x + ky * y + phi)
        for bx, by, amp, sigma in self.bumps:
            z = z + amp * torch.exp(-((x - bx) ** 2 + (y - by) ** 2) / (2 * sigma * sigma))
        for amp, k, theta, phi, fx, fy, radius in self.folds:  # local folds, fading out over ``radius``
            envelope = torch.exp(-((x - fx) ** 2 + (y - fy) ** 2) / (2 * radius * radius))
            z = z + amp * envelope * torch.sin(k * (x * np.cos(theta) + y * np.sin(theta)) + phi)
        return z

    def normals(self, x: Tensor, y: Tensor, frame: float = 0.0, eps: float = 2e-5) -> Tensor:
        """(..., 3) unit normals by central differences."""
        hx = (self(x + eps, y, frame) - self(x - eps, y, frame)) / (2 * eps)
        hy = (self(x, y + eps, frame) - self(x, y - eps, frame)) / (2 * eps)
        n = torch.stack([-hx, -hy, torch.ones_like(hx)], dim=-1)
        return n / n.norm(dim=-1, keepdim=True)


def ray_cast(surface: Surface | HeightMap, origin: Tensor, directions: Tensor, frame: float = 0.0, steps: int = 48,
             refine: int = 18) -> tuple[Tensor, Tensor]:
    """First intersection of rays with the height field.

    Args:
        origin: (3,) camera centre (above the surface).
        directions: (N, 3) unit ray directions.

    Returns:
        t (N,) distance along each ray, hit (N,) bool.
    """
    z_lo, z_hi = surface.z_range
    dz = directions[:, 2]
    down = dz < -1e-6
    safe = torch.where(down, dz, torch.full_like(dz, -1.0))
    t_enter = ((origin[2] - z_hi) / -safe).clamp_min(0)
    t_exit = ((origin[2] - z_lo) / -safe).clamp_min(0)

    def above(t: Tensor) -> Tensor:
        p = origin + t.unsqueeze(-1) * directions
        return p[:, 2] - surface(p[:, 0], p[:, 1], frame)

    lo = t_enter.clone()
    hi = torch.full_like(t_enter, float("inf"))
    found = torch.zeros_like(down)
    prev = t_enter
    for k in range(1, steps + 1):
        t = t_enter + (t_exit - t_enter) * k / steps
        crossed = (above(t) <= 0) & ~found & down
        lo = torch.where(crossed, prev, lo)
        hi = torch.where(crossed, t, hi)
        found |= crossed
        prev = t
    hi = torch.where(found, hi, t_exit)
    for _ in range(refine):
        mid = (lo + hi) / 2
        below = above(mid) <= 0
        hi = torch.where(below, mid, hi)
        lo = torch.where(below, lo, mid)
    return (lo + hi) / 2, found


class HeightMap:
    """A surface baked onto a regular grid over [-extent, extent]^2 and sampled bilinearly: ray marching
    then costs one texture lookup per step instead of evaluating every bump and fold."""

    def __init__(self, surface: Surface, extent: float = 0.16, resolution: int = 1024) -> None:
        self.surface, self.extent = surface, extent
        axis = torch.linspace(-extent, extent, resolution, dtype=torch.float64)
        yy, xx = torch.meshgrid(axis, axis, indexing="ij")
        self.grid = surface(xx, yy).unsqueeze(0).unsqueeze(0)  # (1, 1, R, R), rows = y
        self.breathing, self.period = surface.breathing, surface.breathing_period
        z = self.grid
        top = float(z.max()) * (1 + self.breathing) + 1e-3
        self.z_range = (float(z.min()) - 1e-3 - abs(float(z.min())) * self.breathing, top)
        self.texel = 2 * extent / (resolution - 1)

    def _warp(self, x: Tensor, frame: float) -> tuple[Tensor, float]:
        if not self.breathing:
            return x, 1.0
        phase = 2 * np.pi * frame / self.period
        return x + 0.002 * np.sin(phase), 1 + self.breathing * np.sin(phase)

    def __call__(self, x: Tensor, y: Tensor, frame: float = 0.0) -> Tensor:
        x, scale = self._warp(x, frame)
        grid = torch.stack([x / self.extent, y / self.extent], dim=-1).view(1, 1, -1, 2)
        z = torch.nn.functional.grid_sample(self.grid, grid.to(self.grid.dtype), mode="bilinear",
                                            padding_mode="border", align_corners=True)
        return z.view(x.shape) * scale

    def normals(self, x: Tensor, y: Tensor, frame: float = 0.0) -> Tensor:
        """Normals of the analytic surface: differentiating the bilinear map would give faceted, per-texel
        constant normals that alias into shading noise."""
        return self.surface.normals(x, y, frame)
