"""Camera calibration files: OpenCV FileStorage XML (SPEC Part B 1.7) and registration homographies."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .errors import SceneError

HSI_CALIBRATION = Path("HSI") / "calibration_data.xml"
RGB_CALIBRATION = Path("RGB") / "calibration_data.xml"


@dataclass
class CameraCalibration:
    """Intrinsics (in demosaiced-cube pixels for the HSI camera), distortion and hand-eye transform.

    ``hand_eye_rotation`` / ``hand_eye_translation`` map camera to gripper coordinates (cv2.calibrateHandEye).
    """

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray = field(default_factory=lambda: np.zeros(5))
    hand_eye_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    hand_eye_translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    reprojection_error: float = 0.0


def read_calibration(path: str | Path) -> CameraCalibration:
    """Read ``calibration_data.xml``; a missing file, unreadable XML or a missing or malformed
    ``camera_matrix`` raises SceneError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(path, "calibration file not found")
    try:
        with open(path, "rb") as f:  # OpenCV's own error for an unreadable file names no file
            f.read(1)
    except OSError as exc:
        raise SceneError(path, f"unreadable ({exc.strerror or exc})") from exc
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # OpenCV's Python binding raises SystemError for some parse errors
        raise SceneError(path, f"not a readable OpenCV FileStorage XML ({str(exc).strip()[:200]})") from exc
    if not fs.isOpened():
        raise SceneError(path, "not a readable OpenCV FileStorage XML")
    try:
        k = fs.getNode("camera_matrix").mat()
        if k is None or k.shape != (3, 3) or not np.isfinite(k).all():
            raise SceneError(path, "camera_matrix missing or not a finite 3x3 matrix")
        dist = fs.getNode("dist_coeff").mat()
        rot = fs.getNode("hand_eye_rotation").mat()
        trans = fs.getNode("hand_eye_translation").mat()
        err = fs.getNode("reprojection_error")
        return CameraCalibration(
            camera_matrix=k.astype(np.float64),
            dist_coeffs=np.zeros(5) if dist is None else dist.reshape(-1).astype(np.float64),
            hand_eye_rotation=np.eye(3) if rot is None else rot.astype(np.float64),
            hand_eye_translation=np.zeros(3) if trans is None else trans.reshape(-1).astype(np.float64),
            reprojection_error=0.0 if err.empty() else float(err.real()),
        )
    finally:
        fs.release()


def write_calibration(path: str | Path, calib: CameraCalibration) -> None:
    """Write ``calibration_data.xml`` with the keys the reader (and the reference) use."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("reprojection_error", float(calib.reprojection_error))
    fs.write("camera_matrix", np.asarray(calib.camera_matrix, dtype=np.float64))
    fs.write("dist_coeff", np.asarray(calib.dist_coeffs, dtype=np.float64).reshape(1, -1))
    fs.write("hand_eye_rotation", np.asarray(calib.hand_eye_rotation, dtype=np.float64))
    fs.write("hand_eye_translation", np.asarray(calib.hand_eye_translation, dtype=np.float64).reshape(3, 1))
    fs.release()


def read_homography(path: str | Path) -> np.ndarray:
    """A 3x3 registration homography (``homographies/H_rgb2hsi.npy``)."""
    path = Path(path)
    try:
        h = np.load(path)
    except (OSError, ValueError) as exc:
        raise SceneError(path, f"unreadable homography ({exc})") from exc
    if h.shape != (3, 3) or not np.isfinite(h).all():
        raise SceneError(path, f"expected a finite 3x3 homography, got shape {h.shape}")
    return h.astype(np.float64)


def registration_homographies(k_hsi: np.ndarray, k_rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H_hsi2rgb, H_rgb2hsi) from intrinsics alone, as the reference computes them (SPEC Part B 1.6)."""
    a_h = k_hsi[1, 1] / k_hsi[0, 0]
    a_r = k_rgb[1, 1] / k_rgb[0, 0]
    s = np.diag([1.0, a_h / a_r, 1.0])
    return k_rgb @ s @ np.linalg.inv(k_hsi), k_hsi @ np.linalg.inv(s) @ np.linalg.inv(k_rgb)
