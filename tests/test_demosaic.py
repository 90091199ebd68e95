"""Demosaicing: band order, reference geometry, and the writer's inverse."""

from __future__ import annotations

import numpy as np
import torch

from hykey_lit.data import WAVELENGTHS_NM, demosaic, mosaic_from_cube
from hykey_lit.data.formats.bands import BAND_COL, BAND_ROW
from hykey_lit.data.formats.demosaic import demosaic_literal, demosaic_positions

CELL = {  # docs/protocol.md, Demosaicing: wavelength of the filter at (row, col)
    (0, 0): 570.223, (0, 1): 581.096, (0, 2): 589.134, (0, 3): 596.804,
    (1, 0): 532.396, (1, 1): 545.122, (1, 2): 550.338, (1, 3): 563.194,
    (2, 0): 496.317, (2, 1): 505.908, (2, 2): 513.841, (2, 3): 525.338,
    (3, 0): 458.932, (3, 1): 468.175, (3, 2): 474.430, (3, 3): 484.052,
}


def test_wavelengths_ascending() -> None:
    assert np.all(np.diff(WAVELENGTHS_NM) > 0)
    assert WAVELENGTHS_NM[0] == CELL[(3, 0)] and WAVELENGTHS_NM[9] == CELL[(1, 1)]


def analytic_mosaic(h: int, w: int) -> tuple[np.ndarray, list]:
    """Each cell position (r, c) carries its own linear image of the physical position it sees, with a
    constant that encodes its wavelength."""
    mosaic = np.zeros((4 * h, 4 * w))
    funcs = []
    for (r, c), nm in CELL.items():
        a, b = 0.3 + 0.01 * r, -0.2 + 0.02 * c

        def f(u: np.ndarray, v: np.ndarray, a: float = a, b: float = b, nm: float = nm) -> np.ndarray:
            return nm + a * u + b * v

        j, i = np.meshgrid(np.arange(w), np.arange(h))
        mosaic[r::4, c::4] = f(j + c / 4, i + r / 4)  # site (4i + r, 4j + c) sees macro-pixel point (j + c/4, i + r/4)
        funcs.append(((r, c), f))
    return mosaic, funcs


def test_analytic_bands_in_wavelength_order() -> None:
    h, w = 24, 40
    cube = demosaic(analytic_mosaic(h, w)[0]).double()
    assert cube.shape == (16, h, w)
    _, funcs = analytic_mosaic(h, w)
    by_cell = dict(funcs)
    cols, rows = demosaic_positions(h, w)
    for band in range(16):
        f = by_cell[(BAND_ROW[band], BAND_COL[band])]
        # the band sits on the (0, 0) site grid, stretched by the reference's align_corners resize
        expected = f(cols[band].numpy() + BAND_COL[band] / 4, rows[band].numpy() + BAND_ROW[band] / 4)
        inner = (slice(2, -2), slice(2, -2))
        assert np.abs(cube[band].numpy()[inner] - expected[inner]).max() < 1e-3, band
        assert abs(cube[band].mean().item() - WAVELENGTHS_NM[band]) < 20


def test_fast_demosaic_equals_literal_reference() -> None:
    rng = np.random.default_rng(0)
    mosaic = rng.integers(0, 1024, size=(96, 128)).astype(np.uint16)
    fast, literal = demosaic(mosaic), demosaic_literal(mosaic)
    assert fast.dtype == torch.float32
    assert (fast - literal).abs().max() < 0.05  # counts; float32 rounding of the literal's sample grid


def test_real_size() -> None:
    cube = demosaic(np.zeros((1088, 2048), np.uint16))
    assert cube.shape == (16, 272, 512)


def test_round_trip_cube_mosaic_cube() -> None:
    h, w = 30, 44
    i, j = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    cube = np.stack([100 + 3 * b + 0.7 * j + 0.4 * i for b in range(16)]).astype(np.float32)
    back = demosaic(mosaic_from_cube(cube)).numpy()
    assert np.abs(back - cube)[:, 1:-1, 1:-1].max() < 1e-3  # exact for linear images inside
    assert np.abs(back - cube).max() < 2.0  # the outermost row/column: reflection vs border clamping


def test_round_trip_of_a_textured_cube_is_close() -> None:
    rng = np.random.default_rng(1)
    import torch.nn.functional as F

    base = torch.from_numpy(rng.random((1, 16, 10, 14)))
    cube = F.interpolate(base, size=(40, 56), mode="bicubic", align_corners=True)[0].float() * 500 + 100
    back = demosaic(mosaic_from_cube(cube))
    error = (back - cube)[:, 2:-2, 2:-2].abs().mean()
    # interpolation blurs a little, but far less than a misregistration by a third of a pixel would
    third = (0.67 * cube[:, 2:-2, 2:-2] + 0.33 * cube[:, 2:-2, 3:-1] - cube[:, 2:-2, 2:-2]).abs().mean()
    assert error < 0.5 * third
