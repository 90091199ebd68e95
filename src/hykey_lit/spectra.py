"""Measured spectral tables on one wavelength grid, and the tissue reflectance model.

Reflectance of a semi-infinite turbid medium from its absorption and reduced scattering, by the
diffusion-theory expression for total diffuse reflectance of Farrell, Patterson & Wilson (1992):

    a' = mu_s' / (mu_a + mu_s'),   s = sqrt(3 (1 - a')),
    R  = a'/2 * (1 + exp(-4/3 * A * s)) * exp(-s),   A = (1 + r_d) / (1 - r_d) = 3.25 for n = 1.4.

It is bounded in [0, 0.5] by construction, grows with scattering and falls with absorption: blood-rich and
deoxygenated tissue is darker in the green, fat is bright.
"""

from __future__ import annotations

import csv
import functools
from dataclasses import dataclass
from importlib import resources

import numpy as np

# nm: the range where every table has data, every 2 nm (the band responses are >= 9 nm wide)
WAVELENGTHS = np.arange(450, 701, 2, dtype=np.float64)
# Effective peak value (QE x T) of each band of the calibration file: the bands' relative sensitivity.
BAND_PEAK_QE = np.array([0.231, 0.281, 0.215, 0.290, 0.252, 0.280, 0.287, 0.256, 0.270, 0.212, 0.282, 0.196,
                         0.260, 0.234, 0.229, 0.271])
_LN10 = np.log(10.0)
_FARRELL_A = 3.25


def _read_table(name: str) -> dict[str, np.ndarray]:
    with resources.files("hykey_lit.resources").joinpath("spectra", name).open() as f:
        rows = list(csv.reader(f))
    header, values = rows[0], np.array(rows[1:], dtype=np.float64)
    columns = {h: values[:, i] for i, h in enumerate(header)}
    grid = columns.pop("wavelength_nm")
    return {h: np.interp(WAVELENGTHS, grid, v) for h, v in columns.items()}


@dataclass(frozen=True)
class SpectralTables:
    """Every table sampled on ``WAVELENGTHS`` (450-700 nm, 2 nm)."""

    responses: np.ndarray  # (16, L) band responses with their relative sensitivity
    chromophores: dict[str, np.ndarray]
    scattering: dict[str, np.ndarray]
    illuminants: dict[str, np.ndarray]
    cmf: np.ndarray  # (3, L) x_bar, y_bar, z_bar


@functools.lru_cache(maxsize=1)
def load_tables() -> SpectralTables:
    responses = _read_table("camera_responses.csv")
    cmf = _read_table("cie1931_cmf.csv")
    return SpectralTables(
        responses=np.stack([responses[k] for k in sorted(responses)]) * BAND_PEAK_QE[:, None],
        chromophores=_read_table("chromophores.csv"),
        scattering=_read_table("scattering.csv"),
        illuminants=_read_table("illuminants.csv"),
        cmf=np.stack([cmf["x_bar"], cmf["y_bar"], cmf["z_bar"]]),
    )


def absorption(blood: np.ndarray, saturation: np.ndarray, water: np.ndarray, fat: np.ndarray,
               bilirubin_molar: np.ndarray) -> np.ndarray:
    """mu_a (..., L) in 1/cm from volume fractions (blood, water, fat), oxygen saturation and bilirubin (mol/L)."""
    t = load_tables().chromophores
    b, s, w, f, c = (np.asarray(v, dtype=np.float64)[..., None] for v in
                     (blood, saturation, water, fat, bilirubin_molar))
    bili = np.clip(t["eps_bilirubin_per_M_per_cm"], 0, None)  # the table's noise floor goes negative >585 nm
    return (b * (s * t["mua_hbo2_per_cm"] + (1 - s) * t["mua_hb_per_cm"]) + w * t["mua_water_per_cm"]
            + f * t["mua_fat_per_cm"] + _LN10 * bili * c)


def reduced_scattering(fat: np.ndarray, blood: np.ndarray, base: str = "background") -> np.ndarray:
    """mu_s' (..., L) in 1/cm: a volume-weighted mix of the tissue classes of ``scattering.csv``."""
    t = load_tables().scattering
    f, b = (np.asarray(v, dtype=np.float64)[..., None] for v in (fat, blood))
    rest = np.clip(1 - f - b, 0, 1)
    return rest * t[f"musp_{base}_per_cm"] + f * t["musp_fat_per_cm"] + b * t["musp_blood_per_cm"]


def diffuse_reflectance(mu_a: np.ndarray, mu_s_prime: np.ndarray) -> np.ndarray:
    """Farrell et al. (1992) total diffuse reflectance, elementwise, in [0, 0.5]."""
    albedo = mu_s_prime / (mu_a + mu_s_prime)
    s = np.sqrt(3 * (1 - albedo))
    return albedo / 2 * (1 + np.exp(-4 / 3 * _FARRELL_A * s)) * np.exp(-s)


def band_integrals(spectra: np.ndarray, illuminant: np.ndarray) -> np.ndarray:
    """(..., L) reflectance (or 1 for the light itself) under ``illuminant`` (L,) -> (..., 16) band signals."""
    return (spectra * illuminant) @ load_tables().responses.T


def xyz_integrals(spectra: np.ndarray, illuminant: np.ndarray) -> np.ndarray:
    """(..., L) -> (..., 3) CIE XYZ, normalised so that a perfect white has Y = 1."""
    t = load_tables()
    return (spectra * illuminant) @ t.cmf.T / (illuminant @ t.cmf[1])


def xyz_to_srgb(xyz: np.ndarray) -> np.ndarray:
    """(..., 3) XYZ (D65-relative) -> (..., 3) sRGB in [0, 1] with the sRGB transfer curve."""
    m = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]])
    linear = np.clip(xyz @ m.T, 0, 1)
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(linear, 1 / 2.4) - 0.055)


@functools.lru_cache(maxsize=4)
def bands_to_xyz_matrix(illuminant: str = "cie_led_b4", samples: int = 2000, seed: int = 0,
                        ridge: float = 1e-3) -> np.ndarray:
    """(16, 3) ridge-regularised least-squares map from the camera's band signals to XYZ, fitted on random tissue
    spectra under ``illuminant``: the 16-band-to-sRGB route for data without an RGB camera.

    The plain least-squares map (``ridge=0``) has alternating coefficients up to +-55 that amplify the sensor
    noise: on the demo cubes its red channel is uncorrelated with the generator's CIE rendering (r = 0.0); with
    ``ridge`` = 1e-3 of the mean eigenvalue the coefficients stay below 1 and r = 0.93 / 0.98 / 0.96 (R, G, B)."""
    rng = np.random.default_rng(seed)
    mu_a = absorption(rng.uniform(0, 0.3, samples), rng.uniform(0.3, 1, samples), rng.uniform(0.5, 0.8, samples),
                      rng.uniform(0, 0.6, samples), rng.uniform(0, 5e-5, samples))
    refl = diffuse_reflectance(mu_a, reduced_scattering(rng.uniform(0, 0.6, samples), np.zeros(samples)))
    light = load_tables().illuminants[illuminant]
    bands = band_integrals(refl, light)
    gram = bands.T @ bands
    return np.linalg.solve(gram + ridge * np.trace(gram) / len(gram) * np.eye(len(gram)),
                           bands.T @ xyz_integrals(refl, light))
