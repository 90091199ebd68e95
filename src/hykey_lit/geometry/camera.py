"""Camera geometry: relative poses from camera-to-world poses, a camera looking at a point, and the projection
of pixels with known depth into another view (OpenCV axes: x right, y down, z forward)."""

from __future__ import annotations

import numpy as np


def relative_pose(cam_to_world_a: np.ndarray, cam_to_world_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_ab, t_ab) with X_b = R_ab X_a + t_ab, from two camera-to-world poses (docs/protocol.md, Dataset format)."""
    r_a, c_a = cam_to_world_a[:3, :3], cam_to_world_a[:3, 3]
    r_b, c_b = cam_to_world_b[:3, :3], cam_to_world_b[:3, 3]
    return r_b.T @ r_a, r_b.T @ (c_a - c_b)


def look_at(centre: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """Camera-to-world pose of a camera at ``centre`` looking at ``target``; ``up`` (default world +y) appears
    up in the image."""
    up = np.array([0.0, 1.0, 0.0]) if up is None else up
    z = target - centre
    z = z / np.linalg.norm(z)
    y = -(up - np.dot(up, z) * z)
    if np.linalg.norm(y) < 1e-9:  # looking along ``up``: any perpendicular will do
        y = np.cross(z, [1.0, 0.0, 0.0])
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = centre
    return pose


def project_with_depth(points: np.ndarray, depth0: np.ndarray, k0: np.ndarray, k2: np.ndarray, r: np.ndarray,
                       t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 2) pixels of view 0 -> their (N, 2) pixels in view 2, z in view 2, and whether depth was known."""
    h, w = depth0.shape
    u = np.clip(np.round(points[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.round(points[:, 1]).astype(int), 0, h - 1)
    z = depth0[v, u].astype(np.float64)
    known = z > 0
    rays = np.concatenate([points, np.ones((len(points), 1))], axis=1) @ np.linalg.inv(k0).T
    cam2 = (rays * z[:, None]) @ r.T + t
    pix = cam2 @ k2.T
    return pix[:, :2] / np.where(np.abs(pix[:, 2:]) < 1e-12, 1e-12, pix[:, 2:]), cam2[:, 2], known
