"""One call from a checkpoint to keypoints, for users' own code::

    from hykey_lit import load_detector, match
    from hykey_lit.data import open_scene

    detector = load_detector("runs/demo/checkpoints")  # its best file; or a released checkpoints/hykey/ folder
    found = detector.detect(open_scene("DIR/K4_lap_close_acquisition_...").raw_cube(0), raw=True)
    found.keypoints, found.scores, found.descriptors  # (N, 2) px (x, y), (N,), (N, D) unit rows (a Features)
    other = detector.detect(open_scene("DIR/K4_lap_close_acquisition_...").raw_cube(5), raw=True)
    match(found, other)  # (M, 2) indices of mutual nearest neighbours
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from .checkpoints import load_network
from .features import Features
from .models.masking import CUBE_BANDS as N_BANDS


class Detector:
    """A trained network ready to detect: eval mode, on ``device``, with the band stats it was trained on.

    Attributes:
        network: the rebuilt network (``HyKeyNet`` or a baseline), in eval mode.
        path: the checkpoint file it came from (a folder is resolved to one file).
        layout: ``"hykey_lit"`` or ``"reference"`` (a released HyKey checkpoint).
        band_stats: the per-band normalisation of raw counts (the checkpoint's, else the camera's).
        top_k: keypoints per image by default.
    """

    def __init__(self, path: str | Path, device: str | torch.device = "cpu", top_k: int = 1024) -> None:
        from .data.formats.normalisation import load_band_stats

        loaded = load_network(path, map_location=device)
        self.network = loaded.network.to(device)
        self.path, self.layout, self.device, self.top_k = loaded.path, loaded.layout, torch.device(device), top_k
        self.stats_from_checkpoint = loaded.band_stats is not None
        self.radiometric = loaded.radiometric
        self.band_stats = loaded.band_stats if loaded.band_stats is not None else load_band_stats(None, False)
        self.hyper_parameters = loaded.hyper_parameters

    def normalise(self, counts: Tensor | np.ndarray) -> Tensor:
        """Raw demosaiced counts (16, H, W) or (B, 16, H, W) -> the network's [0, 1] input (the band stats);
        channels after the 16 bands (a ``camera`` model's RGB frame, in [0, 1]) pass unchanged."""
        x = torch.as_tensor(counts, dtype=torch.float32)
        bands = self.band_stats.normalise(x[..., :N_BANDS, :, :])
        return torch.cat([bands, x[..., N_BANDS:, :, :]], dim=-3) if x.shape[-3] > N_BANDS else bands

    @torch.inference_mode()
    def detect(self, cube: Tensor | np.ndarray | list[Tensor | np.ndarray], *, raw: bool = False,
               top_k: int | None = None) -> Features | list[Features]:
        """Keypoints of one cube (C, H, W) or a batch (B, C, H, W).

        Args:
            cube: normalised to [0, 1] as ``Scene.cube`` returns it, or raw counts with ``raw=True``
                (``Scene.raw_cube``), normalised here with the detector's band stats.
            top_k: keypoints per image (default ``self.top_k``).

        Returns:
            ``Features`` of numpy arrays: ``keypoints`` (N, 2) float32 pixels (x, y), ``scores`` (N,),
            ``descriptors`` (N, D) float32 unit rows, ``image_size``; one for a cube, a list for a batch (a
            (B, C, H, W) array or a list of cubes of one size).
        """
        if isinstance(cube, (list, tuple)):  # stacked here: torch's tensor of a list of arrays is slow
            cube = torch.stack([torch.as_tensor(c) for c in cube])
        x = self.normalise(cube) if raw else torch.as_tensor(cube, dtype=torch.float32)
        single = x.dim() == 3
        found = self.network.detect((x[None] if single else x).to(self.device), top_k or self.top_k)
        out = [Features(f.keypoints, f.descriptors, f.scores, f.image_size).numpy() for f in found]
        return out[0] if single else out

    def __repr__(self) -> str:
        return f"Detector({str(self.path)!r}, layout={self.layout!r}, top_k={self.top_k})"


def load_detector(path: str | Path, device: str | torch.device = "cpu", top_k: int = 1024) -> Detector:
    """A ready detector from a checkpoint file or folder: fit's checkpoints and the released HyKey ones alike
    (read without the reference code and without running pickled code). An argument it does not take is a
    ``TypeError`` naming it, never ignored."""
    return Detector(path, device=device, top_k=top_k)
