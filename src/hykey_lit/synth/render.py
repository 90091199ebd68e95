"""Rendering one frame: ray casting, shading, band integration, optics and the sensor.

Light: a laparoscope light at the camera (point source, 1/d^2 falloff) or an overhead surgical light
(directional, plus some ambient). Shading: Lambertian diffuse times the tissue's diffuse reflectance, plus
a Blinn-Phong specular lobe in the light's own colour (wet tissue glare; it saturates pixels). Optics:
cos^4 vignetting and a circular field stop with a dark outside. Sensor: the 16 measured band responses
(through the textures), exposure gain, shot and read noise, a dark level, 10-bit quantisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from ..data.formats.bands import DARK_COUNTS
from ..data.formats.writers import quantise_counts
from ..spectra import band_integrals, load_tables
from .surface import HeightMap, ray_cast

DARK_LEVEL = DARK_COUNTS  # the real camera's 1st percentile is 10-13 counts (docs/protocol.md, Band statistics)
READ_NOISE = 1.2  # counts
ELECTRONS_PER_COUNT = 6.0


def intrinsics(height: int, width: int) -> np.ndarray:
    """A HyKey-like pinhole camera: about 70 deg horizontal field of view, square pixels."""
    f = 0.715 * width
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


@dataclass
class Lighting:
    kind: str  # "lap" (light at the camera) or "surg" (overhead)
    illuminant: str
    # 0.2: highlights still saturate at the lobe's peak; at 0.5 their moving edges make a third of SIFT's matches
    # on the demo cubes (docs/expected_numbers.md, "The demo benchmark").
    specular: float = 0.2
    shininess: float = 90.0
    direction: tuple[float, float, float] = (0.25, -0.15, 1.0)  # towards the overhead light, world frame
    ambient: float = 0.08

    def white_bands(self) -> np.ndarray:
        """(16,) band signals of the light itself (a perfect white)."""
        return band_integrals(np.ones_like(load_tables().illuminants[self.illuminant]),
                              load_tables().illuminants[self.illuminant])


@dataclass
class Frame:
    signal: torch.Tensor  # (16, H, W) expected counts above the dark level, before noise and clipping
    depth: torch.Tensor  # (H, W) z in the camera frame, 0 where no surface is seen
    xyz: torch.Tensor  # (3, H, W) CIE XYZ (white = 1 at the exposure's reference level)
    labels: torch.Tensor  # (H, W) uint8 tissue classes
    seen: torch.Tensor  # (H, W) bool: surface hit inside the field stop


def field_stop(height: int, width: int, radius_fraction: float = 0.56) -> torch.Tensor:
    """(H, W) float: 1 inside the laparoscope's circular image, 0 outside, 1 px soft edge."""
    yy, xx = torch.meshgrid(torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64),
                            indexing="ij")
    r = torch.hypot(xx - (width - 1) / 2, yy - (height - 1) / 2)
    return (radius_fraction * width - r).clamp(0, 1)


def render(height_map: HeightMap, texture: torch.Tensor, labels: torch.Tensor, k: np.ndarray,
           cam_to_world: np.ndarray, size: tuple[int, int], lighting: Lighting, frame: float = 0.0) -> Frame:
    """Render one view of a textured height field."""
    h, w = size
    kinv = torch.from_numpy(np.linalg.inv(k))
    rot = torch.from_numpy(cam_to_world[:3, :3])
    centre = torch.from_numpy(cam_to_world[:3, 3])
    yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64),
                            indexing="ij")
    pix = torch.stack([xx, yy, torch.ones_like(xx)], dim=-1).view(-1, 3)
    rays_cam = pix @ kinv.T
    rays_cam = rays_cam / rays_cam.norm(dim=1, keepdim=True)
    rays = rays_cam @ rot.T
    t, hit = ray_cast(height_map, centre, rays, frame)
    points = centre + t.unsqueeze(1) * rays
    normals = height_map.normals(points[:, 0], points[:, 1], frame)

    if lighting.kind == "lap":
        to_light = centre - points
        dist = to_light.norm(dim=1, keepdim=True)
        l_dir = to_light / dist
        irradiance = (normals * l_dir).sum(1).clamp_min(0) / (dist[:, 0] ** 2) * 0.01  # 1 at 10 cm
        half = l_dir  # coaxial light and view
    else:
        l_dir = torch.tensor(lighting.direction, dtype=torch.float64)
        l_dir = l_dir / l_dir.norm()
        irradiance = (normals @ l_dir).clamp_min(0) + lighting.ambient
        view = -rays
        half = (view + l_dir) / (view + l_dir).norm(dim=1, keepdim=True)
    spec = lighting.specular * (normals * half).sum(1).clamp_min(0).pow(lighting.shininess)
    spec = spec * (irradiance if lighting.kind == "lap" else 1.0)

    # texture lookup at the hit points (texture rows = world y)
    grid = (points[:, :2] / height_map.extent).view(1, 1, -1, 2).to(texture.dtype)
    texels = F.grid_sample(texture, grid, mode="bilinear", padding_mode="border", align_corners=True)[0, :, 0]
    label_grid = F.grid_sample(labels[None, None].float(), grid, mode="nearest", padding_mode="border",
                               align_corners=True)[0, 0, 0]

    optics = rays_cam[:, 2].pow(4) * field_stop(h, w).view(-1)  # cos^4 vignetting, field stop
    seen = hit & (optics > 0)
    shade = (irradiance * optics * seen).to(texels.dtype)
    white = torch.from_numpy(lighting.white_bands()).to(texels.dtype)
    signal = texels[:16] * shade + (spec * optics * seen).to(texels.dtype)[None] * white[:, None]
    xyz = texels[16:] * shade + (spec * optics * seen).to(texels.dtype)[None]
    depth = torch.where(seen, t * rays_cam[:, 2], torch.zeros_like(t))
    return Frame(signal.view(16, h, w), depth.view(h, w).to(torch.float32), xyz.view(3, h, w),
                 label_grid.view(h, w).to(torch.uint8), seen.view(h, w))


def sensor_counts(signal_mosaic: torch.Tensor, gain: float, rng: np.random.Generator, noise: bool = True
                  ) -> np.ndarray:
    """Expected signal at each sensor site -> uint16 10-bit counts: gain, shot and read noise, dark level."""
    mean = signal_mosaic.double().numpy() * gain
    if noise:
        shot = rng.standard_normal(mean.shape) * np.sqrt(np.clip(mean, 0, None) / ELECTRONS_PER_COUNT)
        read = rng.standard_normal(mean.shape) * READ_NOISE
        mean = mean + shot + read
    return quantise_counts(mean + DARK_LEVEL)
