"""Camera calibration files: OpenCV FileStorage XML (docs/protocol.md, Dataset format) and registration homographies."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .errors import SceneError

HSI_CALIBRATION = Path("HSI") / "calibration_data.xml"
RGB_CALIBRATION = Path("RGB") / "calibration_data.xml"
STEREO_CALIBRATION = Path("stereo_calibration.xml")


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
    rvecs: np.ndarray | None = None  # (N, 3) board rotations of the calibration views (Rodrigues)
    tvecs: np.ndarray | None = None  # (N, 3) board translations of the calibration views (metres)


@dataclass
class StereoCalibration:
    """``stereo_calibration.xml``: the RGB camera to the HSI camera, X_hsi = R X_rgb + t (metres), with the
    essential and fundamental matrices of that pair (RGB pixels to HSI pixels: x_hsi^T F x_rgb = 0)."""

    rotation: np.ndarray
    translation: np.ndarray
    essential_matrix: np.ndarray
    fundamental_matrix: np.ndarray
    rms_error: float = 0.0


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
        rvecs, tvecs = fs.getNode("rvecs").mat(), fs.getNode("tvecs").mat()
        return CameraCalibration(
            camera_matrix=k.astype(np.float64),
            dist_coeffs=np.zeros(5) if dist is None else dist.reshape(-1).astype(np.float64),
            hand_eye_rotation=np.eye(3) if rot is None else rot.astype(np.float64),
            hand_eye_translation=np.zeros(3) if trans is None else trans.reshape(-1).astype(np.float64),
            reprojection_error=0.0 if err.empty() else float(err.real()),
            rvecs=None if rvecs is None else rvecs.reshape(-1, 3).astype(np.float64),
            tvecs=None if tvecs is None else tvecs.reshape(-1, 3).astype(np.float64),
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
    if calib.rvecs is not None and calib.tvecs is not None:
        fs.write("rvecs", np.asarray(calib.rvecs, dtype=np.float64).reshape(-1, 3))
        fs.write("tvecs", np.asarray(calib.tvecs, dtype=np.float64).reshape(-1, 3))
    fs.release()


def write_stereo_calibration(path: str | Path, stereo: StereoCalibration) -> None:
    """Write ``stereo_calibration.xml`` with the release's keys."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("stereo_rotation", np.asarray(stereo.rotation, dtype=np.float64))
    fs.write("stereo_translation", np.asarray(stereo.translation, dtype=np.float64).reshape(3, 1))
    fs.write("essential_matrix", np.asarray(stereo.essential_matrix, dtype=np.float64))
    fs.write("fundamental_matrix", np.asarray(stereo.fundamental_matrix, dtype=np.float64))
    fs.write("rms_error", float(stereo.rms_error))
    fs.release()


def read_stereo_calibration(path: str | Path) -> StereoCalibration:
    """Read ``stereo_calibration.xml`` (SceneError naming the file for a missing file or key)."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(path, "stereo calibration file not found")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        raise SceneError(path, f"not a readable OpenCV FileStorage XML ({str(exc).strip()[:200]})") from exc
    try:
        values = {key: fs.getNode(key).mat() for key in ("stereo_rotation", "stereo_translation",
                                                         "essential_matrix", "fundamental_matrix")}
        missing = [k for k, v in values.items() if v is None]
        if missing:
            raise SceneError(path, f"no {missing[0]} in the stereo calibration")
        rms = fs.getNode("rms_error")
        return StereoCalibration(values["stereo_rotation"], values["stereo_translation"].reshape(3),
                                 values["essential_matrix"], values["fundamental_matrix"],
                                 0.0 if rms.empty() else float(rms.real()))
    finally:
        fs.release()


def stereo_from_extrinsics(rotation: np.ndarray, translation: np.ndarray, k_rgb: np.ndarray,
                           k_hsi: np.ndarray) -> StereoCalibration:
    """The stereo calibration of a known RGB-to-HSI transform: E = [t]x R, F = K_hsi^-T E K_rgb^-1."""
    t = np.asarray(translation, dtype=np.float64).reshape(3)
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    e = tx @ rotation
    f = np.linalg.inv(k_hsi).T @ e @ np.linalg.inv(k_rgb)
    return StereoCalibration(np.asarray(rotation, dtype=np.float64), t, e, f, 0.0)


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
    """(H_hsi2rgb, H_rgb2hsi) from intrinsics alone, as the reference computes them (docs/protocol.md, RGB frames)."""
    a_h = k_hsi[1, 1] / k_hsi[0, 0]
    a_r = k_rgb[1, 1] / k_rgb[0, 0]
    s = np.diag([1.0, a_h / a_r, 1.0])
    return k_rgb @ s @ np.linalg.inv(k_hsi), k_hsi @ np.linalg.inv(s) @ np.linalg.inv(k_rgb)
