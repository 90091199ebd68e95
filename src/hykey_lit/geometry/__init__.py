"""Geometry that data, losses, metrics and evaluation all import (downward only: this package imports none of
them): homography warps and in-image tests, camera poses and projection with depth, epipolar geometry from a known
pose, mutual nearest neighbours (``matching.py``: one function per input)."""

from .camera import look_at, project_with_depth, relative_pose
from .epipolar import fundamental_from_pose, sampson_distance
from .homography import in_image, invert_homography, warp_images, warp_points
from .matching import hamming_distance, match_mnn, mnn_of_distances, mnn_of_sparse_distances

__all__ = [
    "fundamental_from_pose", "hamming_distance", "in_image", "invert_homography", "look_at", "match_mnn",
    "mnn_of_distances", "mnn_of_sparse_distances", "project_with_depth", "relative_pose", "sampson_distance",
    "warp_images", "warp_points",
]
