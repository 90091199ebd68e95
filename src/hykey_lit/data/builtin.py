"""The built-in synthetic datasets as the data layer sees them: one folder per (preset, seed, generator version)
in the cache, written once by the provider that ``hykey_lit.synth`` registers on import. The data layer does
not import the generator (docs/architecture.md); ``import hykey_lit`` wires the two.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config_checks import ConfigError


@dataclass(frozen=True)
class BuiltinProvider:
    """``write(folder, preset, seed)`` writes ``folder/robotic``, ``folder/invivo`` and the mark
    ``folder/complete``; ``version`` names the generator's output (a new version is a new folder)."""

    version: int
    write: Callable[[Path, str, int], Any]


_provider: BuiltinProvider | None = None


def register_builtin_data(provider: BuiltinProvider) -> None:
    global _provider
    _provider = provider


def _require() -> BuiltinProvider:
    if _provider is None:
        raise ConfigError("data.synthetic: no built-in data provider is registered (import hykey_lit.synth)")
    return _provider


def cache_folder(cache_dir: str | Path | None = None) -> Path:
    """``cache_dir``, else ``$HYKEY_LIT_CACHE``, else ``~/.cache/hykey_lit``."""
    return Path(cache_dir or os.environ.get("HYKEY_LIT_CACHE", Path.home() / ".cache" / "hykey_lit"))


def builtin_folder(preset: str, seed: int, cache_dir: str | Path | None = None) -> Path:
    """Where the built-in dataset ``preset`` of ``seed`` lives (whether or not it is written yet)."""
    return cache_folder(cache_dir) / f"synth-{preset}-seed{seed}-v{_require().version}"


def provision(folder: Path, preset: str, seed: int) -> None:
    """Write the built-in dataset into ``folder`` unless a complete one is there."""
    if (folder / "complete").exists():
        return
    print(f"generating the {preset!r} synthetic dataset into {folder} (once)")
    _require().write(folder, preset, seed)
