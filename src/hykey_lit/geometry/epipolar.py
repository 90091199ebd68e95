"""Epipolar geometry from a known relative pose (kornia), for the epipolar loss, figures, evaluation and infer."""

from __future__ import annotations

import torch
from kornia.geometry.epipolar import essential_from_Rt, fundamental_from_essential, sampson_epipolar_distance
from torch import Tensor


def fundamental_from_pose(k0: Tensor, k2: Tensor, r: Tensor, t: Tensor) -> Tensor:
    """F with x2^T F x0 = 0 for X2 = R X0 + t, i.e. F = K2^-T [t]x R K0^-1 (kornia).

    Args:
        k0, k2, r: (B, 3, 3) or (3, 3); t: (B, 3) or (3,).

    Returns:
        (B, 3, 3), or (3, 3) for unbatched inputs.
    """
    single = r.dim() == 2
    k0, k2, r, t = (v.unsqueeze(0) if single else v for v in (k0, k2, r, t))
    b = r.shape[0]
    eye = torch.eye(3, device=r.device, dtype=r.dtype).expand(b, 3, 3)
    zero = torch.zeros(b, 3, 1, device=r.device, dtype=r.dtype)
    f = fundamental_from_essential(essential_from_Rt(eye, zero, r, t.reshape(b, 3, 1)), k0, k2)
    return f[0] if single else f


def sampson_distance(points0: Tensor, points2: Tensor, fundamental: Tensor, squared: bool = False) -> Tensor:
    """(B, N, 2), (B, N, 2) corresponding pixels and (B, 3, 3) F -> (B, N) Sampson distance in px (kornia)."""
    return sampson_epipolar_distance(points0, points2, fundamental.to(points0.dtype), squared=squared)
