"""Compute per-band normalisation stats for a dataset (docs/decisions.md).

    python -m hykey_lit.data.stats ROOT [ROOT ...] --out band_stats.npz [--radiometric]

1st/99th percentiles over ``frames_per_scene`` evenly spaced frames of every scene and ``pixels_per_frame``
random pixels each (the reference's recipe: 30 frames, 4000 pixels, seed 42).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..progress import progress_bar
from .formats.normalisation import BandStats, percentile_stats
from .formats.scene import Scene
from .pairs.samplers import evenly_spaced


def compute_band_stats(scenes: Sequence[Scene], frames_per_scene: int = 30, pixels_per_frame: int = 4000,
                       seed: int = 42, progress: bool = True) -> BandStats:
    """Per-band 1st/99th percentiles of the scenes' un-normalised cubes (counts, or reflectance if the scenes
    were opened with ``radiometric=True``)."""
    rng = np.random.default_rng(seed)
    samples = []
    jobs = [(scene, i) for scene in scenes for i in evenly_spaced(len(scene), frames_per_scene)]
    for scene, i in progress_bar(jobs, desc="band stats", disable=not progress):
        cube = scene.raw_cube(i).flatten(1).numpy()
        picks = rng.choice(cube.shape[1], size=min(pixels_per_frame, cube.shape[1]), replace=False)
        samples.append(cube[:, picks].T)
    if not samples:
        raise ValueError("no frames to compute band stats from")
    return percentile_stats(np.concatenate(samples))


if __name__ == "__main__":  # python -m hykey_lit.data.stats: the command is hykey_lit.commands.band_stats
    from ..commands.band_stats import cli

    cli()
