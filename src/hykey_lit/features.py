"""One detector result type, ``Features``, and the one-call matcher, ``match``.

Every detector returns ``Features`` per image (a list for a batch): the networks (tensors, with DKD's
dispersity), ``load_detector`` and the classical baselines (numpy arrays). ``features["keypoints"]`` reads a
field as a mapping would, so code written against the former dicts keeps working.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch

from .geometry import hamming_distance, match_mnn, mnn_of_distances


@dataclass(frozen=True)
class Features:
    """The detections of one image.

    Attributes:
        keypoints: (N, 2) pixels (x, y) = (column, row), float.
        descriptors: (N, D): unit rows (float), or packed binary descriptors (uint8, ORB).
        scores: (N,) detection scores (the score map at the keypoint; SIFT's and ORB's responses), or None.
        image_size: (H, W) of the image the keypoints lie in, or None where unknown.
        dispersity: (N,) DKD's soft-argmax dispersity (the networks only), or None.
    """

    keypoints: Any
    descriptors: Any
    scores: Any = None
    image_size: tuple[int, int] | None = None
    dispersity: Any = None

    def __getitem__(self, key: str) -> Any:
        """``features["keypoints"]``: a field that is set, as a mapping gives it (KeyError for any other)."""
        if key not in self:
            raise KeyError(key)
        return getattr(self, key)

    def __contains__(self, key: object) -> bool:
        return key in self._set_fields()

    def keys(self) -> list[str]:
        return self._set_fields()

    def __iter__(self) -> Iterator[str]:
        return iter(self._set_fields())

    def __len__(self) -> int:
        return int(self.keypoints.shape[0])

    def _set_fields(self) -> list[str]:
        return [f.name for f in fields(self) if f.name != "image_size" and getattr(self, f.name) is not None]

    def numpy(self) -> Features:
        """The same detections with every array field as a numpy array on the CPU (float32 where a tensor was
        floating point)."""
        def plain(value: Any) -> Any:
            if isinstance(value, torch.Tensor):
                value = value.detach().cpu()
                return (value.float() if value.is_floating_point() else value).numpy()
            return value

        return Features(plain(self.keypoints), plain(self.descriptors), plain(self.scores), self.image_size,
                        plain(self.dispersity))


def match(f0: Features | np.ndarray | torch.Tensor, f1: Features | np.ndarray | torch.Tensor) -> np.ndarray:
    """Mutual nearest neighbours of two images' descriptors (``Features`` or the descriptor arrays): by cosine
    for float descriptors, by Hamming distance for packed binary ones (uint8: ORB, as OpenCV's cross-checked
    brute-force matcher). Returns (M, 2) int64 indices (into f0, into f1)."""
    d0 = f0.descriptors if isinstance(f0, Features) else f0
    d1 = f1.descriptors if isinstance(f1, Features) else f1
    d0 = d0.detach().cpu().numpy() if isinstance(d0, torch.Tensor) else np.asarray(d0)
    d1 = d1.detach().cpu().numpy() if isinstance(d1, torch.Tensor) else np.asarray(d1)
    if len(d0) == 0 or len(d1) == 0:
        return np.zeros((0, 2), np.int64)
    if d0.dtype == np.uint8:
        index = mnn_of_distances(hamming_distance(d0, d1)[None])[0][0].numpy()
        rows = np.flatnonzero(index >= 0)
        return np.stack([rows, index[rows]], axis=1).astype(np.int64)
    return match_mnn(torch.from_numpy(d0.astype(np.float32, copy=False)),
                     torch.from_numpy(d1.astype(np.float32, copy=False))).numpy()
