"""Any spectral sampling to the camera's 16 bands, through the measured band responses.

A cube sampled at wavelengths l_1 < ... < l_L is read as a piecewise-linear spectrum; band b of the camera sees

    s_b = sum_g R_b(g) E(g) v(g)          (g: the 2 nm grid of ``spectra.WAVELENGTHS``)

with R_b the band's response (``resources/spectra/camera_responses.csv``) and E the illuminant for reflectance
(radiance or counts already hold the light: E = 1 and each row is normalised to sum 1, so a flat spectrum of c
counts stays c counts). Linear interpolation is linear in v, so the whole map is one (16, L) matrix.
Hand-written because no library maps a spectrum onto a set of measured filter curves (``spectral``'s
``BandResampler`` assumes Gaussian bands).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..data.formats.bands import N_BANDS, WAVELENGTHS_NM

Values = Literal["reflectance", "counts"]
CAMERA_BAND_TOLERANCE_NM = 2.0  # input bands this close to the camera's are the camera's bands
MIN_COVERAGE = 0.9  # share of each band's response weight the input's range must cover


class ResampleError(ValueError):
    """The input's wavelengths cannot give the camera's bands."""


def check_wavelengths(wavelengths: np.ndarray, what: str = "wavelengths") -> np.ndarray:
    """Finite, strictly ascending nanometres (micrometres, values < 10, are converted)."""
    wl = np.asarray(wavelengths, dtype=np.float64).reshape(-1)
    if wl.size == 0 or not np.isfinite(wl).all():
        raise ResampleError(f"{what}: expected finite numbers, got {wl.tolist()[:8]}")
    if wl.max() < 10:  # ENVI headers often give micrometres
        wl = wl * 1000
    if wl.size > 1 and not (np.diff(wl) > 0).all():
        bad = int(np.argmax(np.diff(wl) <= 0))
        raise ResampleError(f"{what}: must be strictly ascending; {wl[bad]:g} nm is followed by {wl[bad + 1]:g} nm "
                            "(reorder the bands and the list together)")
    return wl


def is_camera_sampling(wavelengths: np.ndarray) -> bool:
    wl = np.asarray(wavelengths, dtype=np.float64)
    return wl.size == N_BANDS and bool(np.all(np.abs(wl - WAVELENGTHS_NM) <= CAMERA_BAND_TOLERANCE_NM))


def band_matrix(wavelengths: np.ndarray, values: Values = "reflectance", illuminant: str = "cie_led_b3"
                ) -> np.ndarray:
    """(16, L) matrix M with camera bands = M @ input samples (see the module docstring).

    Input already at the camera's 16 bands is passed through: the identity for counts, the white signal of
    each band (a perfect white under ``illuminant``) for reflectance.
    """
    from ..spectra import WAVELENGTHS, load_tables

    wl = check_wavelengths(wavelengths)
    tables = load_tables()
    if illuminant not in tables.illuminants:
        raise ResampleError(f"unknown illuminant {illuminant!r}; choose one of {sorted(tables.illuminants)}")
    light = tables.illuminants[illuminant] if values == "reflectance" else np.ones_like(WAVELENGTHS)
    weights = tables.responses * light  # (16, G)
    if is_camera_sampling(wl):
        if values == "counts":
            return np.eye(N_BANDS)
        return np.diag(weights.sum(axis=1))
    inside = (wl[0] <= WAVELENGTHS) & (wl[-1] >= WAVELENGTHS)
    coverage = (weights * inside).sum(axis=1) / weights.sum(axis=1)
    if coverage.min() < MIN_COVERAGE:
        b = int(np.argmin(coverage))
        raise ResampleError(f"the input covers {wl[0]:g}-{wl[-1]:g} nm: only {100 * coverage[b]:.0f}% of the "
                            f"response of the camera's {WAVELENGTHS_NM[b]:.0f} nm band (at least "
                            f"{100 * MIN_COVERAGE:.0f}% needed; the camera sees 450-700 nm)")
    # interpolation weights: the grid samples as linear combinations of the input samples (zero outside)
    interp = np.stack([np.interp(WAVELENGTHS, wl, np.eye(len(wl))[i], left=0.0, right=0.0)
                       for i in range(len(wl))], axis=1) if len(wl) > 1 else inside[:, None].astype(np.float64)
    matrix = weights @ interp  # (16, L)
    if values == "counts":
        matrix = matrix / matrix.sum(axis=1, keepdims=True)
    return matrix


def to_camera_bands(cube: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """(H, W, L) -> (H, W, 16) float64."""
    if cube.shape[-1] != matrix.shape[1]:
        raise ResampleError(f"cube has {cube.shape[-1]} bands, the wavelength list {matrix.shape[1]}")
    return cube.astype(np.float64) @ matrix.T
