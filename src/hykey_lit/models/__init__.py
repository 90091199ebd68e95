"""Networks and keypoint detection."""

from .base import DenseKeypointNet
from .baselines import HSAlikeNet, HSSPNNet
from .dkd import DetectedKeypoints, detect_keypoints, sample_descriptors, sample_map, simple_nms
from .hykey_net import HyKeyNet
from .masking import intensity_mask
from .registry import NETWORKS, UnregisteredNetwork, network_class, register_network, registered_networks

__all__ = [
    "NETWORKS",
    "DenseKeypointNet",
    "HSAlikeNet",
    "HSSPNNet",
    "DetectedKeypoints",
    "HyKeyNet",
    "detect_keypoints",
    "intensity_mask",
    "sample_descriptors",
    "sample_map",
    "simple_nms",
    "UnregisteredNetwork",
    "network_class",
    "register_network",
    "registered_networks",
]
