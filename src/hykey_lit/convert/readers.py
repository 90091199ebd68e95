"""Read the spectral cubes users have: ENVI, per-band PNG/TIFF folders, .npy / .mat / HDF5 arrays.

Every reader returns a ``SpectralCube``: an (H, W, L) array and its L wavelengths in nm, or raises
``SceneError`` naming the file and what is wrong.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..config_checks import ConfigError
from ..data.formats.errors import SceneError
from .resample import ResampleError, check_wavelengths

IMAGE_SUFFIXES = {".png", ".tif", ".tiff"}
ARRAY_SUFFIXES = {".npy", ".mat", ".h5", ".hdf5"}
WAVELENGTH_KEYS = ("wavelengths", "wavelength", "wavelengths_nm", "bands", "wl", "lambda")
_NUMBER = re.compile(r"(\d+(?:\.\d+)?)")


@dataclass
class SpectralCube:
    path: Path
    data: np.ndarray  # (H, W, L)
    wavelengths: np.ndarray  # (L,) nm, ascending
    kind: str  # envi, bands, npy, mat, hdf5

    @property
    def integer(self) -> bool:
        return self.data.dtype.kind in "ui"


def parse_wavelengths(text: str) -> np.ndarray:
    """``450,460,470``, ``450:700:10`` (inclusive) or a text/CSV file of numbers."""
    path = Path(text)
    if path.is_file():
        numbers = [float(m) for m in _NUMBER.findall(path.read_text())]
        if not numbers:
            raise SceneError(path, "no wavelengths in the file")
        return np.array(numbers)
    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
        else:
            return np.array([float(v) for v in text.split(",") if v.strip()])
    except ValueError as exc:
        raise ValueError(f"--wavelengths {text!r}: expected 450,460,... or start:stop:step or a file") from exc
    if not step > 0 or not stop > start:
        raise ConfigError(f"--wavelengths {text!r}: start:stop:step needs start < stop and a step > 0")
    return np.arange(start, stop + step / 2, step)


def cube_inputs(path: Path) -> list[Path]:
    """The cubes one input names: a cube file, an ENVI header, a folder of band images (one cube), or a folder
    of cube files (one cube each, sorted)."""
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise SceneError(path, "not found")
    files = sorted(p for p in path.iterdir() if p.is_file())
    if any(p.suffix.lower() in IMAGE_SUFFIXES for p in files):
        return [path]
    cubes = [p for p in files if p.suffix.lower() in ARRAY_SUFFIXES | {".hdr"}]
    if not cubes:
        raise SceneError(path, "no cubes here (.hdr, .npy, .mat, .h5 files or PNG/TIFF band images)")
    return cubes


def read_cube(path: Path, wavelengths: np.ndarray | None = None, key: str | None = None) -> SpectralCube:
    """One cube; ``wavelengths`` overrides what the file says (and is needed where it says nothing)."""
    try:
        if path.is_dir():
            data, wl, kind = _band_images(path, wavelengths)
        elif path.suffix.lower() == ".hdr":
            data, wl, kind = _envi(path)
        elif path.suffix.lower() == ".npy":
            data, wl, kind = np.load(path, allow_pickle=False), None, "npy"
        elif path.suffix.lower() == ".mat":
            data, wl, kind = _mat(path, key)
        elif path.suffix.lower() in (".h5", ".hdf5"):
            data, wl, kind = _hdf5(path, key)
        else:
            raise SceneError(path, f"unknown cube format {path.suffix!r} (ENVI .hdr, .npy, .mat, .h5, or a folder of "
                                   "PNG/TIFF band images)")
    except ImportError as exc:
        raise SceneError(path, f"reading this format needs {exc.name}: pip install -e \".[convert]\"") from exc
    except (OSError, ValueError) as exc:
        if isinstance(exc, SceneError):
            raise
        raise SceneError(path, f"unreadable ({exc})") from exc
    wl = wavelengths if wavelengths is not None else wl
    if wl is None:
        raise SceneError(path, "the file holds no wavelength list: give one with --wavelengths")
    try:
        wl = check_wavelengths(wl, "wavelength list")
    except ResampleError as exc:
        raise SceneError(path, str(exc)) from exc
    data = _bands_last(path, np.asarray(data), len(wl))
    if data.dtype.kind not in "uif":
        raise SceneError(path, f"dtype {data.dtype} is not numeric")
    if data.dtype.kind == "f" and not np.isfinite(data).all():
        raise SceneError(path, f"{int((~np.isfinite(data)).sum())} NaN or infinite values")
    if float(data.min()) < 0:
        raise SceneError(path, f"negative values (min {float(data.min()):g}): expected reflectance or counts")
    return SpectralCube(path, data, wl, kind)


def _bands_last(path: Path, data: np.ndarray, n: int) -> np.ndarray:
    if data.ndim != 3:
        raise SceneError(path, f"expected a 3-D cube (H, W, bands), got shape {data.shape}")
    if data.shape[2] == n:
        return data
    if data.shape[0] == n:  # (bands, H, W)
        return np.moveaxis(data, 0, -1)
    raise SceneError(path, f"shape {data.shape} has no axis of {n} bands (the wavelength list has {n})")


def _envi(path: Path) -> tuple[np.ndarray, np.ndarray | None, str]:
    import spectral.io.envi as envi

    try:
        image = envi.open(str(path))
    except Exception as exc:  # spectral raises its own error types for a missing or bad data file
        raise SceneError(path, f"ENVI: {exc}") from exc
    _check_envi_size(path, image)
    wl = image.metadata.get("wavelength")
    return np.asarray(image.load()), None if wl is None else np.array([float(v) for v in wl]), "envi"


def _check_envi_size(header: Path, image: object) -> None:
    """The data file holds the bytes its header promises: a truncated file, or a ``data type`` of the wrong
    width, is refused here (``spectral`` would fail half way through ``load`` with an EOFError)."""
    data_file = Path(image.fid.name)  # type: ignore[attr-defined]
    rows, cols, bands, width, offset = (int(getattr(image, k)) for k in
                                        ("nrows", "ncols", "nbands", "sample_size", "offset"))
    need = offset + rows * cols * bands * width
    have = data_file.stat().st_size
    promise = (f"the header {header.name} promises {rows} lines x {cols} samples x {bands} bands of "
               f"{width}-byte values ({need:,} bytes)")
    if have < need:
        raise SceneError(data_file, f"holds {have:,} bytes, but {promise}: truncated, or the wrong 'data type'")
    if have >= 2 * need:
        raise SceneError(data_file, f"holds {have:,} bytes, at least twice what {promise}: the wrong 'data type' "
                                    "or dimensions?")


def _band_images(folder: Path, wavelengths: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None, str]:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    bands, names = [], []
    for f in files:
        image = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise SceneError(f, "unreadable image")
        if image.ndim != 2:
            raise SceneError(f, f"a band image must be single-channel, got shape {image.shape}")
        if bands and image.shape != bands[0].shape:
            raise SceneError(f, f"shape {image.shape}, expected {bands[0].shape} like {files[0].name}")
        if bands and image.dtype != bands[0].dtype:  # one scale per cube: an 8-bit band is not a 16-bit one
            raise SceneError(f, f"{_depth(image)} image among the {_depth(bands[0])} bands of {files[0].name}: "
                                "one bit depth per cube (convert them alike first)")
        bands.append(image)
        names.append(f.stem)
    wl = None
    if wavelengths is None:
        found = [_NUMBER.findall(n) for n in names]
        if not all(found):
            missing = next(f for f, n in zip(files, found) if not n)
            raise SceneError(missing, "no wavelength in the file name (e.g. band_532nm.png): give --wavelengths")
        wl = np.array([float(n[-1]) for n in found])
        order = np.argsort(wl, kind="stable")  # files named by wavelength sort by number, not by text
        bands, wl = [bands[i] for i in order], wl[order]
    return np.stack(bands, axis=-1), wl, "bands"


def _depth(image: np.ndarray) -> str:
    return f"{8 * image.dtype.itemsize}-bit" if image.dtype.kind in "ui" else f"{image.dtype} (floating-point)"


def _wavelengths_in(mapping: dict) -> np.ndarray | None:
    for name in WAVELENGTH_KEYS:
        if name in mapping:
            return np.asarray(mapping[name], dtype=np.float64).reshape(-1)
    return None


def _pick_array(arrays: dict[str, np.ndarray], key: str | None, path: Path) -> np.ndarray:
    if key is not None:
        if key not in arrays:
            raise SceneError(path, f"no array {key!r}; it holds {sorted(arrays)}")
        return arrays[key]
    cubes = {k: v for k, v in arrays.items() if getattr(v, "ndim", 0) == 3}
    if len(cubes) != 1:
        raise SceneError(path, f"{len(cubes)} 3-D arrays ({sorted(cubes)}): name the cube with --key")
    return next(iter(cubes.values()))


def _mat(path: Path, key: str | None) -> tuple[np.ndarray, np.ndarray | None, str]:
    from scipy.io import loadmat

    try:
        content = {k: v for k, v in loadmat(str(path)).items() if not k.startswith("__")}
    except NotImplementedError:  # MATLAB v7.3 files are HDF5, with the axes in reverse order
        data, wl, _ = _hdf5(path, key)
        return data.transpose(2, 1, 0), wl, "mat"
    return _pick_array(content, key, path), _wavelengths_in(content), "mat"


def _hdf5(path: Path, key: str | None) -> tuple[np.ndarray, np.ndarray | None, str]:
    import h5py

    with h5py.File(path, "r") as f:
        arrays: dict[str, np.ndarray] = {}
        f.visititems(lambda name, obj: arrays.__setitem__(name, obj) if isinstance(obj, h5py.Dataset) else None)
        cube = np.asarray(_pick_array(arrays, key, path)[()])
        small = {k.split("/")[-1]: v[()] for k, v in arrays.items() if v.ndim <= 2 and v.size < 10_000}
        return cube, _wavelengths_in(small), "hdf5"
