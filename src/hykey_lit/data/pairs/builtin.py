"""The built-in synthetic datasets as the data layer sees them: one folder per (preset, seed, generator version)
in the cache, written once by the provider that ``hykey_lit.synth`` registers on import. The data layer does
not import the generator's code (docs/architecture.md): it names the plugin module and imports it on first
use, as a plugin is loaded.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import random
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ...config_checks import ConfigError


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


PROVIDER_MODULE = "hykey_lit.synth"  # registers itself on import: the plugin, named, not imported statically


def _require() -> BuiltinProvider:
    if _provider is None:
        importlib.import_module(PROVIDER_MODULE)  # the generator pulls in its renderer: only when asked for
    if _provider is None:
        raise ConfigError(f"data.synthetic: {PROVIDER_MODULE} registered no built-in data provider")
    return _provider


def cache_folder(cache_dir: str | Path | None = None) -> Path:
    """``cache_dir``, else ``$HYKEY_LIT_CACHE``, else ``~/.cache/hykey_lit``."""
    return Path(cache_dir or os.environ.get("HYKEY_LIT_CACHE", Path.home() / ".cache" / "hykey_lit"))


def builtin_folder(preset: str, seed: int, cache_dir: str | Path | None = None) -> Path:
    """Where the built-in dataset ``preset`` of ``seed`` lives (whether or not it is written yet)."""
    return cache_folder(cache_dir) / f"synth-{preset}-seed{seed}-v{_require().version}"


@contextlib.contextmanager
def global_state_kept() -> Iterator[None]:
    """Python's, numpy's and torch's global random states and torch's thread count as they were on entry.

    Provisioning runs after ``seed_everything``: a run whose data were generated in its own process must train
    as one that found them cached (docs/decisions.md), whatever a provider draws or sets."""
    states = random.getstate(), np.random.get_state(), torch.get_num_threads()
    with torch.random.fork_rng(devices=[]):
        try:
            yield
        finally:
            random.setstate(states[0])
            np.random.set_state(states[1])
            torch.set_num_threads(states[2])


def provision(folder: Path, preset: str, seed: int) -> None:
    """Write the built-in dataset into ``folder`` unless a complete one is there; the global random states
    are left as they were (``global_state_kept``)."""
    if (folder / "complete").exists():
        return
    print(f"generating the {preset!r} synthetic dataset into {folder} (once)")
    with global_state_kept():
        _require().write(folder, preset, seed)
