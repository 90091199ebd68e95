"""4x4 snapshot-mosaic demosaicing with the reference geometry, and its inverse for writers.

docs/protocol.md, Demosaicing; docs/decisions.md: sub-sample each band, shift it bilinearly onto the (0, 0) sensor site
at full
mosaic resolution (reflection padding, align_corners), then resize back to the small grid with
align_corners=True. The shipped intrinsics were calibrated on exactly this output, including the small
stretch that align_corners introduces, so the two steps are reproduced literally (a single composed sample
would differ by up to a rounding of the interpolation where a resize tap straddles a grid knot). Values stay
float (docs/decisions.md, Data: no cast back to integers).
"""

from __future__ import annotations

import functools

import numpy as np
import torch
import torch.nn.functional as F

from .bands import BAND_COL, BAND_ROW, MOSAIC, N_BANDS


def _check_mosaic(mosaic: torch.Tensor) -> None:
    if mosaic.dim() != 2:
        raise ValueError(f"a raw mosaic is 2-D (rows, cols), got shape {tuple(mosaic.shape)}")
    rows, cols = mosaic.shape
    if rows % MOSAIC or cols % MOSAIC or rows < 2 * MOSAIC or cols < 2 * MOSAIC:
        raise ValueError(f"mosaic sides must be multiples of {MOSAIC} and at least {2 * MOSAIC}, got {rows}x{cols}")


def subsample_bands(mosaic: torch.Tensor) -> torch.Tensor:
    """(R, C) mosaic -> (16, R/4, C/4) bands in ascending wavelength order, each on its own sensor sites."""
    _check_mosaic(mosaic)
    cells = mosaic.reshape(mosaic.shape[0] // MOSAIC, MOSAIC, mosaic.shape[1] // MOSAIC, MOSAIC)
    # Two advanced indices split by a slice: PyTorch puts the band axis first, giving (16, h, w).
    return cells[:, torch.as_tensor(BAND_ROW), :, torch.as_tensor(BAND_COL)]


def demosaic_literal(mosaic: np.ndarray | torch.Tensor) -> torch.Tensor:
    """The two-step reference demosaic, written out (kept as the specification ``demosaic`` is tested
    against). Same arguments and result as ``demosaic``."""
    small = subsample_bands(_as_float_tensor(mosaic))  # (16, h, w)
    _, h, w = small.shape
    full_h, full_w = h * MOSAIC, w * MOSAIC
    # Full-resolution positions in small-grid units, shifted by each band's cell offset.
    xs = torch.arange(full_w, dtype=torch.float32) / MOSAIC
    ys = torch.arange(full_h, dtype=torch.float32) / MOSAIC
    col_shift = torch.as_tensor(BAND_COL, dtype=torch.float32).view(-1, 1, 1) / MOSAIC
    row_shift = torch.as_tensor(BAND_ROW, dtype=torch.float32).view(-1, 1, 1) / MOSAIC
    gx = (xs.view(1, 1, -1) - col_shift) / (w - 1) * 2 - 1
    gy = (ys.view(1, -1, 1) - row_shift) / (h - 1) * 2 - 1
    grid = torch.stack(torch.broadcast_tensors(gx, gy), dim=-1)  # (16, full_h, full_w, 2)
    full = F.grid_sample(small.unsqueeze(1), grid, mode="bilinear", padding_mode="reflection",
                         align_corners=True)
    return F.interpolate(full.transpose(0, 1), size=(h, w), mode="bilinear", align_corners=True)[0]


def demosaic(mosaic: np.ndarray | torch.Tensor) -> torch.Tensor:
    """Demosaic one raw frame.

    Both reference steps are linear and separable (the shift grid varies along one axis at a time), so the
    whole pipeline is, per band, ``A_b @ small_b @ B_b^T`` with small (h x h) and (w x w) matrices, built once
    per size by running the literal operations on identity matrices. Same numbers as ``demosaic_literal``
    (up to float rounding), about 10x faster on a 1088 x 2048 frame.

    Args:
        mosaic: (R, C) raw counts, R and C multiples of 4 (the real camera: 1088 x 2048).

    Returns:
        (16, R/4, C/4) float32 cube in counts, bands ascending in wavelength (459 ... 597 nm).
    """
    small = subsample_bands(_as_float_tensor(mosaic))
    rows_op, cols_op = _demosaic_operators(small.shape[1], small.shape[2])
    return rows_op @ small @ cols_op.transpose(1, 2)


def _as_float_tensor(array: np.ndarray | torch.Tensor) -> torch.Tensor:
    tensor = array if isinstance(array, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(array))
    return tensor.to(torch.float32)


def _axis_operator(n: int, shift: float) -> torch.Tensor:
    """(n, n): shift-sample at 4x resolution with reflection, then align-corners resize back, along one axis."""
    full = n * MOSAIC
    basis = torch.eye(n, dtype=torch.float64).view(n, 1, 1, n).expand(n, 1, 2, n)  # 2 rows: H must be > 1
    gx = (torch.arange(full, dtype=torch.float64) / MOSAIC - shift) / (n - 1) * 2 - 1
    grid = torch.stack([gx, torch.full_like(gx, -1.0)], dim=-1).view(1, 1, full, 2).expand(n, 1, full, 2)
    sampled = F.grid_sample(basis, grid, mode="bilinear", padding_mode="reflection", align_corners=True)
    sample_op = sampled[:, 0, 0].T  # (full, n)
    resize_op = F.interpolate(torch.eye(full, dtype=torch.float64).unsqueeze(1), size=n, mode="linear",
                              align_corners=True)[:, 0].T  # (n, full)
    return resize_op @ sample_op


@functools.lru_cache(maxsize=8)
def _demosaic_operators(h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    rows = torch.stack([_axis_operator(h, r / MOSAIC) for r in BAND_ROW]).to(torch.float32)
    cols = torch.stack([_axis_operator(w, c / MOSAIC) for c in BAND_COL]).to(torch.float32)
    return rows, cols


def demosaic_positions(h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Where output pixel (i, j) of band b samples its own small band image: (cols, rows), each (16, h, w).

    This is the composed geometry of ``demosaic`` (exact in the interior for images linear in position).
    """
    sx = (MOSAIC * w - 1) / (MOSAIC * (w - 1))
    sy = (MOSAIC * h - 1) / (MOSAIC * (h - 1))
    cols = torch.arange(w, dtype=torch.float64).view(1, 1, w) * sx
    rows = torch.arange(h, dtype=torch.float64).view(1, h, 1) * sy
    col_shift = torch.as_tensor(BAND_COL, dtype=torch.float64).view(-1, 1, 1) / MOSAIC
    row_shift = torch.as_tensor(BAND_ROW, dtype=torch.float64).view(-1, 1, 1) / MOSAIC
    return (cols - col_shift).expand(N_BANDS, h, w), (rows - row_shift).expand(N_BANDS, h, w)


def mosaic_from_cube(cube: np.ndarray | torch.Tensor) -> torch.Tensor:
    """Encode a cube as the raw mosaic whose demosaic reproduces it (the writers' inverse of ``demosaic``).

    Sensor site (4i + r_b, 4j + c_b) of band b sees the point that output pixel (i, j) shows shifted by the
    band's cell offset; the cube is bilinearly sampled there (border-clamped).

    Args:
        cube: (16, h, w) values in any unit.

    Returns:
        (4h, 4w) float32 mosaic (the caller quantises).
    """
    cube_t = _as_float_tensor(cube)
    if cube_t.dim() != 3 or cube_t.shape[0] != N_BANDS:
        raise ValueError(f"a cube is (16, h, w), got shape {tuple(cube_t.shape)}")
    _, h, w = cube_t.shape
    sx = (MOSAIC * w - 1) / (MOSAIC * (w - 1))
    sy = (MOSAIC * h - 1) / (MOSAIC * (h - 1))
    j = torch.arange(w, dtype=torch.float32).view(1, 1, w)
    i = torch.arange(h, dtype=torch.float32).view(1, h, 1)
    col = (j + torch.as_tensor(BAND_COL, dtype=torch.float32).view(-1, 1, 1) / MOSAIC) / sx
    row = (i + torch.as_tensor(BAND_ROW, dtype=torch.float32).view(-1, 1, 1) / MOSAIC) / sy
    grid = torch.stack(torch.broadcast_tensors(col / (w - 1) * 2 - 1, row / (h - 1) * 2 - 1), dim=-1)
    sites = F.grid_sample(cube_t.unsqueeze(1), grid, mode="bilinear", padding_mode="border",
                          align_corners=True)[:, 0]  # (16, h, w): band b's value at its sites
    mosaic = torch.empty(h * MOSAIC, w * MOSAIC)
    cells = mosaic.view(h, MOSAIC, w, MOSAIC)
    cells[:, torch.as_tensor(BAND_ROW), :, torch.as_tensor(BAND_COL)] = sites
    return mosaic
