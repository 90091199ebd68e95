"""What the loss terms read: both views' keypoints and dense maps, and the ground-truth geometry. Expensive
intermediate results (correspondences, the fundamental matrices) are computed once, on first use, so a term
whose weight is 0 costs nothing."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from torch import Tensor

from ..geometry import fundamental_from_pose
from .correspondences import PlanarCorrespondences, planar_correspondences
from .keypoints import KeypointSet


@dataclass
class LossContext:
    """One training batch, seen by every loss term.

    Planar part (all B samples): ``keypoints0``/``keypoints1`` and ``scores0``/``scores1`` (B, 1, H, W) of I0 and
    I1 = H_01(I0). Epipolar part (the B2 samples with a real second view): ``epi_keypoints0`` /
    ``keypoints2`` (detections only), intrinsics ``K0``/``K2`` and pose ``R_02``/``t_02``.
    """

    keypoints0: KeypointSet
    keypoints1: KeypointSet
    scores0: Tensor
    scores1: Tensor
    h01: Tensor
    gt_threshold: float = 5.0
    epi_keypoints0: KeypointSet | None = None
    keypoints2: KeypointSet | None = None
    K0: Tensor | None = None  # noqa: N815
    K2: Tensor | None = None  # noqa: N815
    R_02: Tensor | None = None  # noqa: N815
    t_02: Tensor | None = None

    @property
    def size(self) -> tuple[int, int]:
        return self.scores0.shape[-2], self.scores0.shape[-1]

    @property
    def has_epipolar(self) -> bool:
        return self.keypoints2 is not None and self.keypoints2.points.shape[0] > 0

    @cached_property
    def planar(self) -> PlanarCorrespondences:
        k0, k1 = self.keypoints0, self.keypoints1
        return planar_correspondences(k0.points, k0.valid, k1.points, k1.valid, self.h01, self.size,
                                      self.gt_threshold)

    @cached_property
    def similarity01(self) -> Tensor:
        """(B, K0, K1) cosine similarities of the planar pair's descriptors."""
        return self.keypoints0.descriptors @ self.keypoints1.descriptors.transpose(1, 2)

    @cached_property
    def fundamental02(self) -> Tensor:
        """(B2, 3, 3) F with x2^T F x0 = 0, from the ground-truth pose: F = K2^-T [t]x R K0^-1."""
        assert self.R_02 is not None and self.t_02 is not None and self.K0 is not None and self.K2 is not None
        return fundamental_from_pose(self.K0, self.K2, self.R_02, self.t_02)
