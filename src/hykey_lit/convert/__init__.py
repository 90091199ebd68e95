"""The converter for users' cubes, its own package above the data formats it writes
(``python -m hykey_lit.convert``): readers for ENVI, per-band image folders and .npy / .mat / HDF5 arrays
(``readers.py``), resampling of any spectral sampling to the camera's 16 bands (``resample.py``), and the
scenes they become (``scenes.py``); the command is ``hykey_lit.commands.convert``."""

from .readers import SpectralCube, cube_inputs, parse_wavelengths, read_cube
from .resample import ResampleError, band_matrix, to_camera_bands

__all__ = ["ResampleError", "SpectralCube", "band_matrix", "cube_inputs", "parse_wavelengths", "read_cube",
           "to_camera_bands"]
