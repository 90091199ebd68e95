"""Photometric augmentation for hyperspectral cubes (docs/protocol.md, Training samples), seeded per sample.

kornia's augmentation modules draw from the global torch RNG, which breaks the (seed, epoch, index)
reproducibility the data layer guarantees, and its colour jitter assumes RGB; the few point operations are
therefore drawn here from an explicit generator, and the blur is kornia's filter.
"""

from __future__ import annotations

import numpy as np
import torch
from kornia.filters import gaussian_blur2d


def photometric_augment(image: torch.Tensor, strength: float, rng: np.random.Generator,
                        dark_below: float = 0.01) -> torch.Tensor:
    """Spectral gain and tilt, brightness and contrast jitter, blur and noise; s = 0 is the identity.

    Args:
        image: (C, H, W) in [0, 1].
        strength: s in [0, 1] (training default 0.25).
        rng: per-sample generator.

        dark_below: pixels whose band mean is below this (outside the field stop, warped-out borders) keep
            their values: the reference's contrast blend lifts them above the validity threshold (docs/protocol.md).

    Returns:
        (C, H, W) in [0, 1].
    """
    s = float(np.clip(strength, 0.0, 1.0))
    if s == 0:
        return image
    c = image.shape[0]
    dark = image.mean(dim=0, keepdim=True) < dark_below
    out = (image * (1 + 0.2 * s * rng.uniform(-1, 1))).clamp(0, 1)
    t = torch.linspace(-1, 1, c, dtype=image.dtype).view(c, 1, 1)
    a1, a2 = 0.1 * s * rng.uniform(-1, 1), 0.05 * s * rng.uniform(-1, 1)
    out = (out * (1 + a1 * t + a2 * t * t)).clamp(0, 1)
    if rng.uniform() < 0.9:
        out = (out * rng.uniform(1 - 0.2 * s, 1 + 0.2 * s)).clamp(0, 1)
        f = rng.uniform(1 - 0.2 * s, 1 + 0.2 * s)
        out = (out * f + out.mean() * (1 - f)).clamp(0, 1)
    if rng.uniform() < 0.35:
        low = max(1e-6, 0.1 * s)
        sigma = rng.uniform(low, max(low + 1e-6, 0.6 * s))
        k = 5 if s >= 0.5 else 3
        out = gaussian_blur2d(out.unsqueeze(0), (k, k), (sigma, sigma), border_type="reflect")[0]
    if rng.uniform() < 0.5:
        noise = torch.from_numpy(rng.standard_normal(out.shape).astype(np.float32)).to(out.dtype)
        out = out + 0.05 * s * noise
    return torch.where(dark, image, out.clamp(0, 1))
