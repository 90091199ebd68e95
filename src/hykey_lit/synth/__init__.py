"""Synthetic hyperspectral laparoscopy written in the real on-disk formats; registered as the data layer's
built-in datasets (``data.synthetic: demo``)."""

from ..data.pairs.builtin import BuiltinProvider, register_builtin_data
from .generate import GENERATOR_VERSION, PRESETS, generate

register_builtin_data(BuiltinProvider(GENERATOR_VERSION, lambda folder, preset, seed: generate(folder, preset, seed)))

__all__ = ["PRESETS", "generate"]
