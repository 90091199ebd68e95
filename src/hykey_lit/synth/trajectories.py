"""Camera paths of the robotic dataset (the paper): hemispherical sweeps at two distances and a trocar
(remote centre of motion) trajectory; and a hand-held path for in-vivo scenes. Poses are camera-to-world
4x4 matrices with OpenCV camera axes (x right, y down, z forward), world z up, metres."""

from __future__ import annotations

import numpy as np

from ..geometry.camera import look_at


def hemisphere_sweep(target: np.ndarray, radius: float, n: int, rng: np.random.Generator,
                     sweep_deg: float = 100.0, cycles: float = 1.0) -> list[np.ndarray]:
    """Camera on a sphere around ``target``: azimuth sweeps ``cycles * sweep_deg`` (at most 360), elevation waves
    between 55 and 80 deg. ``cycles`` > 1 makes a longer scene at the same motion between neighbouring frames."""
    az0 = rng.uniform(0, 2 * np.pi)
    t = np.linspace(0, 1, n)
    azimuth = az0 + np.radians(min(sweep_deg * cycles, 360.0)) * t
    wave = rng.uniform(0.8, 1.5) * cycles
    elevation = np.radians(67.5 + 12.5 * np.sin(2 * np.pi * t * wave + rng.uniform(0, np.pi)))
    poses = []
    for az, el in zip(azimuth, elevation):
        c = target + radius * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        poses.append(look_at(c, target + rng.normal(0, 5e-4, 3), up=np.array([-np.sin(az), np.cos(az), 0.0])))
    return poses


def trocar_path(target: np.ndarray, n: int, rng: np.random.Generator, height: float = 0.2, cycles: float = 1.0
                ) -> list[np.ndarray]:
    """Remote centre of motion: the scope pivots about a fixed trocar point above the organ and slides in/out;
    ``cycles`` as in `hemisphere_sweep`."""
    rcm = target + np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), height])
    t = np.linspace(0, cycles, n)
    tilt_x = np.radians(15) * np.sin(2 * np.pi * t + rng.uniform(0, np.pi))
    tilt_y = np.radians(15) * np.sin(2 * np.pi * 0.7 * t + rng.uniform(0, np.pi))
    insertion = 0.06 + 0.025 * np.sin(2 * np.pi * 1.3 * t)
    axis = (target - rcm) / np.linalg.norm(target - rcm)
    poses = []
    for ax, ay, s in zip(tilt_x, tilt_y, insertion):
        d = axis + np.array([np.tan(ax), np.tan(ay), 0.0])
        d = d / np.linalg.norm(d)
        c = rcm + s * d
        poses.append(look_at(c, c + d))
    return poses


def handheld_path(target: np.ndarray, n: int, rng: np.random.Generator, distance: float = 0.09) -> list[np.ndarray]:
    """Smooth wandering views from 7-11 cm, for in-vivo-format scenes."""
    t = np.linspace(0, 1, n)
    wander = np.stack([0.02 * np.sin(2 * np.pi * (t * rng.uniform(0.5, 1.2)) + rng.uniform(0, 6)) for _ in range(3)])
    poses = []
    for i in range(n):
        c = target + np.array([wander[0, i], wander[1, i], distance + wander[2, i]])
        poses.append(look_at(c, target + 0.5 * np.array([wander[1, i], wander[0, i], 0.0])))
    return poses
