"""A 3x3 convolution of a bilinearly upsampled map, computed without the upsampled map.

HyKey's head convolves the concatenation of three upsampled encoder maps. For the coarsest map (128 channels
at 1/8 resolution) that is 57% of the head's work, spent on an input that is smooth by construction. Both
operations are linear and the upsampling is separable and acts per channel, so

    conv3x3(U f)[o] = sum_{dy, dx} A_dy (M_{dy,dx} f) B_dx^T

where M_{dy,dx} is the 1x1 channel mix of kernel tap (dy, dx) (done at low resolution), and A_dy / B_dx are
the row / column interpolation matrices shifted by the tap (zero outside: the conv's zero padding). The
result equals the direct computation up to float rounding, for about a sixth of the operations at 272x512.
"""

from __future__ import annotations

import functools

import torch
import torch.nn.functional as F
from torch import Tensor


@functools.lru_cache(maxsize=32)
def _interpolation_matrix(n_in: int, n_out: int) -> Tensor:
    """(n_out, n_in) float64 matrix of 1D linear interpolation with align_corners=True."""
    eye = torch.eye(n_in, dtype=torch.float64).unsqueeze(1)  # n_in signals of length n_in
    return F.interpolate(eye, size=n_out, mode="linear", align_corners=True)[:, 0].T.contiguous()


def _shifted_taps(n_in: int, n_full: int, n_keep: int, device: torch.device, dtype: torch.dtype) -> Tensor:
    """(n_keep, 3 * n_in): row r, block k holds interpolation row r + k - 1 of the full grid (0 outside
    [0, n_keep), the conv's zero padding at the edge of the map it sees)."""
    m = _interpolation_matrix(n_in, n_full)[:n_keep]
    zero = m.new_zeros(1, n_in)
    taps = [torch.cat([zero, m[:-1]]), m, torch.cat([m[1:], zero])]
    return torch.cat(taps, dim=1).to(device=device, dtype=dtype)


def conv3x3_of_upsampled(features: Tensor, weight: Tensor, full_size: tuple[int, int],
                         keep: tuple[int, int]) -> Tensor:
    """``conv2d(interpolate(features, full_size, bilinear, align_corners)[..., :rows, :cols], weight, pad=1)``.

    Args:
        features: (B, C, h, w) low-resolution map.
        weight: (O, C, 3, 3) convolution weight (no bias).
        full_size: (H, W) size the map is upsampled to.
        keep: (rows, cols) <= (H, W): the top-left crop that is convolved (its edge is zero-padded).

    Returns:
        (B, O, rows, cols), channels-last.
    """
    b, c, h, w = features.shape
    o = weight.shape[0]
    rows, cols = keep
    dtype = features.dtype
    a = _shifted_taps(h, full_size[0], rows, features.device, dtype)  # (rows, 3h)
    bx = _shifted_taps(w, full_size[1], cols, features.device, dtype)  # (cols, 3w)
    # g[b, dy, i, dx, j, o]: the channel mix of each kernel tap, at low resolution.
    g = torch.einsum("ocyx,bcij->byixjo", weight.to(dtype), features)
    t = bx @ g.reshape(b, 3 * h, 3 * w, o)  # (B, 3h, cols, O): columns interpolated and summed over dx
    out = a @ t.reshape(b, 3 * h, cols * o)  # (B, rows, cols * O): rows interpolated and summed over dy
    return out.view(b, rows, cols, o).permute(0, 3, 1, 2)
