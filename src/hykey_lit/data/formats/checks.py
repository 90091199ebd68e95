"""Checks of what a scene's files hold: frames in the camera's units, references, intrinsics. Each problem that
is certainly wrong raises ``SceneError`` naming the file; a plausible but suspicious one warns once, with
numbers (docs/protocol.md, Demosaicing: raw frames are 10-bit counts, 0-1023)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .bands import MOSAIC, N_BANDS, RAW_INDEX, WAVELENGTHS_NM
from .errors import SceneError

COUNT_MAX = 1023  # 10-bit counts
SATURATED_WARNING = 0.05  # warn above this fraction of saturated pixels
_warned: set[str] = set()


def warn_once(path: Path, message: str) -> None:
    key = f"{path}:{message.split(':')[0]}"
    if key not in _warned:
        _warned.add(key)
        warnings.warn(f"{path}: {message}", UserWarning, stacklevel=3)


def check_counts(path: Path, frame: np.ndarray, reference: bool = False) -> None:
    """A raw frame (mosaic or cube) must hold 10-bit counts: not uint8, not negative, not above 1023, not all
    zero, not reflectance-like floats in [0, 1]."""
    if frame.dtype == np.uint8:
        raise SceneError(path, "uint8 frame: the camera's raw frames are 10-bit counts (0-1023), stored as uint16")
    lo, hi = float(frame.min()), float(frame.max())
    if lo < 0:
        raise SceneError(path, f"negative values (min {lo:g}): raw frames are counts 0-{COUNT_MAX}")
    if hi > COUNT_MAX:
        raise SceneError(path, f"values above 10 bits (max {hi:g} > {COUNT_MAX}): raw frames are counts "
                               f"0-{COUNT_MAX} (12- or 16-bit data: shift them to 10 bits)")
    if hi == 0:
        raise SceneError(path, "all-zero frame")
    if frame.dtype.kind == "f" and hi <= 1.0:
        raise SceneError(path, f"float values in [{lo:g}, {hi:g}]: reflectance or normalised data, but frames "
                               f"must be raw 10-bit counts (0-{COUNT_MAX}); multiply by the counts of white")
    if not reference:
        saturated = float((frame >= COUNT_MAX).mean())
        if saturated == 1.0:
            raise SceneError(path, f"every pixel is saturated (>= {COUNT_MAX})")
        if saturated > SATURATED_WARNING:
            warn_once(path, f"suspicious: {100 * saturated:.1f}% of the pixels are saturated (>= {COUNT_MAX})")
        check_bands_vary(path, frame)


def check_bands_vary(path: Path, frame: np.ndarray) -> None:
    """A band with one value over the whole frame is a missing or dead band (or a cube padded to 16 bands)."""
    if frame.ndim == 3:  # H x W x 16, ascending wavelength
        per_band = frame.reshape(-1, frame.shape[-1])
        lo, hi = per_band.min(axis=0), per_band.max(axis=0)
    else:  # raw mosaic: band b at cell offset RAW_INDEX[b]
        h, w = frame.shape[0] // MOSAIC, frame.shape[1] // MOSAIC
        cells = frame.reshape(h, MOSAIC, w, MOSAIC).transpose(1, 3, 0, 2).reshape(N_BANDS, -1)[RAW_INDEX]
        lo, hi = cells.min(axis=1), cells.max(axis=1)
    constant = np.flatnonzero(lo == hi)
    if constant.size:
        b = int(constant[0])
        raise SceneError(path, f"band {b} ({WAVELENGTHS_NM[b]:.0f} nm) is constant ({float(lo[b]):g}) over the frame"
                               f"{f', as are {constant.size - 1} more' if constant.size > 1 else ''}: a missing or "
                               "dead band? (python -m hykey_lit.convert resamples other spectral samplings)")


WAVELENGTH_FILE = "wavelengths_nm.txt"  # optional, beside HSI/: the frames' band wavelengths, in order


def check_wavelength_file(path: Path) -> None:
    """A scene's stated band order must be the camera's: 16 ascending wavelengths, each within 2 nm of its band."""
    try:
        values = np.array([float(v) for v in path.read_text().replace(",", " ").split()])
    except ValueError as exc:
        raise SceneError(path, f"expected 16 numbers (nm), one per band ({exc})") from exc
    if values.size != N_BANDS:
        raise SceneError(path, f"{values.size} wavelengths, the camera has {N_BANDS} bands")
    if not (np.diff(values) > 0).all():
        i = int(np.argmax(np.diff(values) <= 0))
        raise SceneError(path, f"wavelengths not in ascending order ({values[i]:g} nm before {values[i + 1]:g} nm): "
                               "frames must hold the bands from 459 to 597 nm (reorder the bands)")
    far = np.abs(values - WAVELENGTHS_NM) > 2.0
    if far.any():
        b = int(np.argmax(far))
        raise SceneError(path, f"band {b} is at {values[b]:g} nm, the camera's is {WAVELENGTHS_NM[b]:.1f} nm: "
                               "resample with python -m hykey_lit.convert")


def check_references(white_path: Path, white: np.ndarray, dark: np.ndarray) -> None:
    """White above dark over most pixels (swapped references divide by a negative range)."""
    if float(white.max()) == 0:
        raise SceneError(white_path, "all-zero white reference")
    below = float((white.astype(np.float64) <= dark.astype(np.float64)).mean())
    if below > 0.5:
        raise SceneError(white_path, f"white <= dark at {100 * below:.0f}% of the pixels: are the white and dark "
                                     "references swapped?")


def check_intrinsics(path: Path, k: np.ndarray, size: tuple[int, int]) -> None:
    """fx, fy > 0, a non-singular K, and the principal point inside the (H, W) cube (intrinsics in raw-mosaic
    pixels put it outside: they are 4x those of the cube)."""
    h, w = size
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    if fx <= 0 or fy <= 0:
        raise SceneError(path, f"camera_matrix: fx and fy must be > 0, got fx={fx:g}, fy={fy:g}")
    if abs(np.linalg.det(k)) < 1e-12 or abs(k[2, 2]) < 1e-12:
        raise SceneError(path, f"camera_matrix is singular: {k.tolist()}")
    if not (0 <= cx <= w - 1 and 0 <= cy <= h - 1):
        raise SceneError(path, f"principal point ({cx:g}, {cy:g}) lies outside the {w}x{h} cube (intrinsics of "
                               "the raw mosaic? they must be in demosaiced-cube pixels, docs/protocol.md, "
                               "Dataset format)")


def check_poses_move(path: Path, poses: dict[int, np.ndarray]) -> None:
    """Warn when a posed scene's camera never moves: every real pair then has no baseline."""
    centres = np.array([p[:3, 3] for p in poses.values()])
    if len(centres) > 1 and float(np.ptp(centres, axis=0).max()) < 1e-6:
        warn_once(path, f"suspicious: the camera never moves over {len(centres)} poses (all real pairs have no "
                        "baseline; the epipolar term will sit at its cap)")
