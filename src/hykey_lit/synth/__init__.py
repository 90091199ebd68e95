"""Synthetic hyperspectral laparoscopy written in the real on-disk formats."""

from .generate import PRESETS, generate

__all__ = ["PRESETS", "generate"]
