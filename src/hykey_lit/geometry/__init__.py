"""Geometry that data, losses, metrics and evaluation all import (downward only: this package imports none of
them): homography warps and in-image tests, camera poses and projection with depth, epipolar geometry from a known
pose, mutual nearest neighbours."""

from .camera import look_at, project_with_depth, relative_pose
from .epipolar import fundamental_from_pose, sampson_distance
from .homography import in_image, invert_homography, warp_images, warp_points
from .matching import (
    first_best,
    hamming_distance,
    mutual_nearest,
    mutual_nearest_indices,
    mutual_nearest_matches,
    mutual_nearest_pairs,
    mutual_nearest_within,
)

__all__ = [
    "first_best", "fundamental_from_pose", "hamming_distance", "in_image", "invert_homography", "look_at",
    "mutual_nearest", "mutual_nearest_indices", "mutual_nearest_matches", "mutual_nearest_pairs",
    "mutual_nearest_within", "project_with_depth", "relative_pose", "sampson_distance", "warp_images",
    "warp_points",
]
