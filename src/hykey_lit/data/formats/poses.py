"""Camera poses: ``hsi_poses.csv`` (camera-to-world, docs/protocol.md, Dataset format) and relative poses."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import torch
from kornia.geometry.conversions import quaternion_to_rotation_matrix, rotation_matrix_to_quaternion

from ...geometry.camera import relative_pose  # noqa: F401 - where data users have found it
from .errors import SceneError, read_csv_rows

QUATERNION_NORM_TOLERANCE = 1e-3
POSE_COLUMNS = ["frame_id", "link_position_x", "link_position_y", "link_position_z", "link_orientation_w",
                "link_orientation_x", "link_orientation_y", "link_orientation_z", "transformation_matrix"]


def read_poses(path: str | Path) -> dict[int, np.ndarray]:
    """frame_id -> 4x4 camera-to-world (world = robot base, metres). The quaternion is read scalar-first."""
    path = Path(path)
    rows = read_csv_rows(path, "pose file", POSE_COLUMNS[:8])
    ids, centres, quats = [], [], []
    for line, row in enumerate(rows, start=2):
        try:
            ids.append(int(row["frame_id"]))
            centres.append([float(row[f"link_position_{a}"]) for a in "xyz"])
            quats.append([float(row[f"link_orientation_{a}"]) for a in "wxyz"])
        except (TypeError, ValueError) as exc:
            raise SceneError(path, f"line {line}: not a number ({exc})") from exc
    q = torch.tensor(quats, dtype=torch.float64)
    norms = q.norm(dim=1)
    good = torch.isfinite(norms) & (norms > 1e-6) & torch.from_numpy(np.isfinite(centres).all(axis=1))
    if not good.all():
        line = int(torch.nonzero(~good)[0, 0]) + 2
        raise SceneError(path, f"line {line}: non-finite position or zero quaternion")
    # a file of unit quaternions written with 6 to 10 digits is within 1e-5 of norm 1; far from it the rotation
    # was not what was written (a column swap, a scale, a stub), and normalising it would hide that
    far = (norms - 1).abs() > QUATERNION_NORM_TOLERANCE
    if far.any():
        line = int(torch.nonzero(far)[0, 0]) + 2
        raise SceneError(path, f"line {line}: the quaternion (w, x, y, z) has norm {float(norms[line - 2]):.6g}, not "
                               f"1 (within {QUATERNION_NORM_TOLERANCE:g}): not a rotation as written")
    rotations = quaternion_to_rotation_matrix(q / norms[:, None]).numpy()
    if len(set(ids)) != len(ids):
        raise SceneError(path, "duplicate frame_id rows")
    poses = {}
    for fid, rot, c in zip(ids, rotations, centres):
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rot, c
        poses[fid] = pose
    return poses


def pose_quaternions(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses -> (N, 4) unit quaternions of their rotations, scalar first (w, x, y, z)."""
    return rotation_matrix_to_quaternion(torch.from_numpy(np.ascontiguousarray(poses[:, :3, :3]))).numpy()


def write_poses(path: str | Path, poses: dict[int, np.ndarray]) -> None:
    """Write camera-to-world poses in the real file's column layout."""
    path = Path(path)
    ids = sorted(poses)
    mats = np.stack([poses[i] for i in ids]).astype(np.float64)
    quats = pose_quaternions(mats)  # (w, x, y, z)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(POSE_COLUMNS)
        for fid, mat, q in zip(ids, mats, quats):
            flat = "[" + " ".join(f"{v:.10g}" for v in mat.reshape(-1)) + "]"
            writer.writerow([fid, *(f"{v:.10g}" for v in mat[:3, 3]), *(f"{v:.10g}" for v in q), flat])
