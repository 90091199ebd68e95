"""Loss terms, correspondences and the epipolar schedule."""

from .context import LossContext
from .correspondences import PlanarCorrespondences, mutual_nearest, planar_correspondences
from .keypoints import KeypointSet, local_nms, training_keypoints
from .schedule import EpipolarSchedule
from .terms import (
    LOSS_TERMS,
    PAPER_WEIGHTS,
    DescriptorLoss,
    DispersityPeakLoss,
    EpipolarLoss,
    ReliabilityLoss,
    ReprojectionLoss,
)

__all__ = [
    "LOSS_TERMS", "PAPER_WEIGHTS", "DescriptorLoss", "DispersityPeakLoss", "EpipolarLoss", "EpipolarSchedule",
    "KeypointSet", "LossContext", "PlanarCorrespondences", "ReliabilityLoss", "ReprojectionLoss", "local_nms",
    "mutual_nearest", "planar_correspondences", "training_keypoints",
]
