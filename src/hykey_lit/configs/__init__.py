"""The packaged configs (``demo``, ``paper``, ``tiny``, and the ``hs_alike`` / ``hsspn`` network overrides)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def packaged_config(name: str) -> str:
    """Path of a packaged config (``demo``, ``paper``, ``tiny``); other names are returned unchanged."""
    stem = name[:-5] if name.endswith(".yaml") else name
    candidate = resources.files("hykey_lit.configs").joinpath(f"{stem}.yaml")
    return str(candidate) if not Path(name).is_file() and candidate.is_file() else name
