"""The synthetic rig's RGB camera and calibration: the release's second camera, its intrinsics, its stereo
offset from the HSI camera, the hand-eye transform and the ChArUco board views of the calibration files.

The RGB camera sits ``baseline`` metres beside the HSI camera with the same orientation; its frames are
registered to the cube's grid by the intrinsics-only homography the release uses (``registration_homographies``),
which is exact only for a zero baseline: with one, scene points off infinity keep a parallax of
f * baseline / depth pixels, as on the real rig. Square pixels on both cameras make the release's aspect
correction S the identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..data.formats.calibration import (
    CameraCalibration,
    StereoCalibration,
    registration_homographies,
    stereo_from_extrinsics,
)

RGB_ASPECT = 2448 / 2048  # the release's FLIR camera, W / H
RGB_HFOV_DEG = 75.0  # wider than the HSI camera's ~70 deg, so the registered RGB covers the cube
BASELINE_M = 0.0015  # the RGB camera's centre 1.5 mm along the HSI camera's x axis, same orientation


@dataclass(frozen=True)
class Rig:
    hsi_k: np.ndarray
    rgb_k: np.ndarray
    rgb_size: tuple[int, int]  # (H, W) of the raw RGB frame
    rgb_to_hsi: np.ndarray  # 4x4: X_hsi = T X_rgb
    hand_eye: np.ndarray  # 4x4 HSI camera -> gripper

    def rgb_pose(self, hsi_cam_to_world: np.ndarray) -> np.ndarray:
        """The RGB camera's camera-to-world pose for the HSI camera's."""
        return hsi_cam_to_world @ self.rgb_to_hsi

    @property
    def registration(self) -> np.ndarray:
        """H_rgb2hsi: RGB pixels to cube pixels (the release's formula, from intrinsics alone)."""
        return registration_homographies(self.hsi_k, self.rgb_k)[1]


def make_rig(hsi_k: np.ndarray, cube_size: tuple[int, int], baseline: float = BASELINE_M,
             rgb_size: tuple[int, int] | None = None) -> Rig:
    """The rig of a dataset of ``cube_size`` cubes; the RGB frames are 1.5x the cube's rows at the release's
    aspect unless ``rgb_size`` (H, W) is given (the release's 2048 x 2448)."""
    rgb_h = 2 * round(0.75 * cube_size[0]) if rgb_size is None else rgb_size[0]  # even
    rgb_w = 2 * round(rgb_h * RGB_ASPECT / 2) if rgb_size is None else rgb_size[1]
    f = (rgb_w / 2) / np.tan(np.radians(RGB_HFOV_DEG / 2))
    rgb_k = np.array([[f, 0.0, (rgb_w - 1) / 2], [0.0, f, (rgb_h - 1) / 2], [0.0, 0.0, 1.0]])
    rgb_to_hsi = np.eye(4)
    rgb_to_hsi[0, 3] = baseline  # the RGB camera's centre at x = +baseline in the HSI camera's frame
    # a scope held 15 cm from the flange, its image turned by 90 deg on the gripper
    hand_eye = np.eye(4)
    hand_eye[:3, :3] = cv2.Rodrigues(np.array([0.0, 0.0, np.pi / 2]))[0]
    hand_eye[:3, 3] = [0.01, -0.02, 0.15]
    return Rig(hsi_k, rgb_k, (rgb_h, rgb_w), rgb_to_hsi, hand_eye)


def board_views(k: np.ndarray, size: tuple[int, int], n: int = 6) -> tuple[np.ndarray, np.ndarray, float]:
    """(rvecs, tvecs, RMS reprojection error in px) of ``n`` views of the release's 37x37 ChArUco board (5 mm
    squares) about 12 cm in front of a camera: corners detected with 0.1 px noise, poses by ``solvePnP``."""
    rng = np.random.default_rng(42)  # fixed: the calibration files do not depend on the dataset's seed
    grid = np.stack(np.meshgrid(np.arange(37), np.arange(37)), -1).reshape(-1, 2) * 0.005 - 0.09
    board = np.concatenate([grid, np.zeros((len(grid), 1))], 1)
    rvecs, tvecs, residuals = [], [], []
    for _ in range(n):
        rvec = rng.uniform(-0.35, 0.35, 3) * np.array([1, 1, 0.5])
        tvec = np.array([rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(0.11, 0.14)])
        pts = cv2.projectPoints(board, rvec, tvec, k, np.zeros(5))[0].reshape(-1, 2)
        keep = (pts[:, 0] >= 0) & (pts[:, 0] < size[1]) & (pts[:, 1] >= 0) & (pts[:, 1] < size[0])
        seen = pts[keep] + rng.normal(0, 0.1, (int(keep.sum()), 2))
        _, r, t = cv2.solvePnP(board[keep], seen, k, np.zeros(5))
        residuals.append(cv2.projectPoints(board[keep], r, t, k, np.zeros(5))[0].reshape(-1, 2) - seen)
        rvecs.append(r.reshape(3))
        tvecs.append(t.reshape(3))
    error = float(np.sqrt(np.mean(np.concatenate(residuals) ** 2) * 2))
    return np.stack(rvecs), np.stack(tvecs), error


def calibrations(rig: Rig, cube_size: tuple[int, int]) -> tuple[CameraCalibration, CameraCalibration,
                                                                 StereoCalibration]:
    """The HSI and RGB ``calibration_data.xml`` contents and ``stereo_calibration.xml`` of the rig."""
    hsi_r, hsi_t, hsi_err = board_views(rig.hsi_k, cube_size)
    rgb_r, rgb_t, rgb_err = board_views(rig.rgb_k, rig.rgb_size)
    hsi = CameraCalibration(camera_matrix=rig.hsi_k, hand_eye_rotation=rig.hand_eye[:3, :3],
                            hand_eye_translation=rig.hand_eye[:3, 3], reprojection_error=hsi_err,
                            rvecs=hsi_r, tvecs=hsi_t)
    rgb_hand_eye = rig.hand_eye @ rig.rgb_to_hsi  # RGB camera -> HSI camera -> gripper
    rgb = CameraCalibration(camera_matrix=rig.rgb_k, hand_eye_rotation=rgb_hand_eye[:3, :3],
                            hand_eye_translation=rgb_hand_eye[:3, 3], reprojection_error=rgb_err,
                            rvecs=rgb_r, tvecs=rgb_t)
    stereo = stereo_from_extrinsics(rig.rgb_to_hsi[:3, :3], rig.rgb_to_hsi[:3, 3], rig.rgb_k, rig.hsi_k)
    return hsi, rgb, stereo
