"""Per-band normalisation with 1st/99th-percentile statistics (docs/protocol.md, Band statistics; docs/decisions.md)."""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from .bands import N_BANDS
from .errors import NPY_ERRORS, SceneError

# package resource: the real camera's raw-count stats (docs/protocol.md, Band statistics)
DEFAULT_STATS = "band_stats.npz"


@dataclass(frozen=True)
class BandStats:
    """Per-band lower/upper bounds: out_c = clip((x_c - lo_c) / (hi_c - lo_c), 0, 1)."""

    lo: np.ndarray
    hi: np.ndarray

    def normalise(self, cube: torch.Tensor) -> torch.Tensor:
        """(C, H, W) or (B, C, H, W) -> same shape in [0, 1]; NaNs become 0."""
        c = cube.shape[-3]
        if c != len(self.lo):
            raise ValueError(f"band stats hold {len(self.lo)} bands, the cube has {c}")
        shape = (c, 1, 1)
        lo = torch.as_tensor(self.lo, dtype=cube.dtype, device=cube.device).view(shape)
        span = torch.as_tensor(self.hi - self.lo, dtype=cube.dtype, device=cube.device).view(shape)
        span = torch.where(span > 0, span, torch.full_like(span, 1e-8))
        return torch.nan_to_num(((cube - lo) / span).clamp_(0, 1), nan=0.0)


def load_band_stats(path: str | Path | None = None, radiometric: bool = False) -> BandStats:
    """Read a stats file with keys ``spectral_raw_lo/hi`` (and ``spectral_reflectance_lo/hi``).

    ``path=None`` uses the packaged raw-count stats of the real camera. Radiometrically calibrated data need
    reflectance stats: compute them with ``python -m hykey_lit.data.stats``. A missing file or key is an
    error, never a silent per-image min-max (the reference's fallback; docs/decisions.md, Data).
    """
    key = "spectral_reflectance" if radiometric else "spectral_raw"
    if path is None:
        source = resources.files("hykey_lit.resources").joinpath(DEFAULT_STATS)
        with resources.as_file(source) as default:
            return load_band_stats(default, radiometric)
    path = Path(path)
    if path.exists() and not path.is_file():
        raise SceneError(path, "not a regular file (a FIFO, socket or device?)")
    try:
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise SceneError(path, "band stats must be an .npz archive of arrays")
            if f"{key}_lo" not in data or f"{key}_hi" not in data:
                hint = " (compute reflectance stats with `python -m hykey_lit.data.stats ROOT --radiometric`)" \
                    if radiometric else ""
                raise SceneError(path, f"no {key}_lo/{key}_hi in band stats{hint}")
            arrays = data[f"{key}_lo"], data[f"{key}_hi"]
            if any(a.dtype.kind not in "uif" for a in arrays):
                raise SceneError(path, f"{key}_lo/_hi must be numeric, got {arrays[0].dtype} and {arrays[1].dtype}")
            lo, hi = (a.astype(np.float64) for a in arrays)
    except SceneError:
        raise
    except (*NPY_ERRORS, KeyError, zipfile.BadZipFile) as exc:
        raise SceneError(path, f"unreadable band stats ({' '.join(str(exc).split())[:200]})") from exc
    if lo.shape != hi.shape or lo.ndim != 1:
        raise SceneError(path, f"band stats lo/hi must be two (C,) arrays, got {lo.shape} and {hi.shape}")
    bad = np.flatnonzero(~(lo < hi))
    if bad.size:
        b = int(bad[0])
        raise SceneError(path, f"{key}: lo >= hi for {bad.size} band(s), first band {b} ({lo[b]:g} >= {hi[b]:g})")
    return BandStats(lo, hi)


def save_band_stats(path: str | Path, raw: BandStats | None = None, reflectance: BandStats | None = None,
                    meta: dict | None = None) -> None:
    """Write a stats file in the reference's layout (float32 arrays + a JSON ``meta`` string)."""
    arrays: dict[str, np.ndarray] = {"meta": np.array(json.dumps(meta or {}))}
    for key, stats in (("spectral_raw", raw), ("spectral_reflectance", reflectance)):
        if stats is not None:
            arrays[f"{key}_lo"] = stats.lo.astype(np.float32)
            arrays[f"{key}_hi"] = stats.hi.astype(np.float32)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **arrays)


def percentile_stats(samples: np.ndarray, low: float = 1.0, high: float = 99.0) -> BandStats:
    """(N, C) pixel samples -> per-band percentiles."""
    if samples.ndim != 2 or samples.shape[1] != N_BANDS:
        raise ValueError(f"expected (N, {N_BANDS}) samples, got {samples.shape}")
    return BandStats(np.percentile(samples, low, axis=0), np.percentile(samples, high, axis=0))
