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


def _read_storage(path: Path, what: str, matrices: tuple[str, ...], reals: tuple[str, ...] = ()
                  ) -> tuple[dict[str, np.ndarray | None], dict[str, float | None]]:
    """The named matrices and numbers of an OpenCV FileStorage file (None where a key is absent); every
    failure of OpenCV's parser (not XML, not a map, a node of another type) is the SceneError naming the file."""
    if not path.is_file():
        raise SceneError(path, f"{what} file not found" if not path.exists() else
                         "not a regular file (a FIFO, socket or device?)")
    try:
        with open(path, "rb") as f:  # OpenCV's own error for an unreadable file names no file
            f.read(1)
    except OSError as exc:
        raise SceneError(path, f"unreadable ({exc.strerror or exc})") from exc
    fs = None
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        if not fs.isOpened() or not fs.root().isMap():
            raise SceneError(path, "not a readable OpenCV FileStorage XML")
        mats = {key: fs.getNode(key).mat() for key in matrices}
        numbers: dict[str, float | None] = {}
        for key in reals:
            node = fs.getNode(key)
            numbers[key] = None if node.empty() else float(node.real()) if node.isReal() or node.isInt() else \
                _bad(path, f"{key} is not a number")
        for key, value in mats.items():
            if value is not None and (not isinstance(value, np.ndarray) or value.dtype.kind not in "uif"
                                      or not np.isfinite(value).all()):
                raise SceneError(path, f"{key} is not a finite numeric matrix")
        return mats, numbers
    except (cv2.error, SystemError) as exc:  # OpenCV's Python binding raises SystemError for some parse errors
        message = " ".join(str(exc).split())[:200]
        raise SceneError(path, f"not a readable OpenCV FileStorage XML ({message})") from exc
    finally:
        if fs is not None:
            fs.release()


def _bad(path: Path, why: str) -> float:
    raise SceneError(path, why)


def _sized(path: Path, key: str, value: np.ndarray | None, size: int | None) -> np.ndarray | None:
    """``value`` as float64, flattened, or None; a matrix of another element count is the SceneError."""
    if value is None:
        return None
    if (size is not None and value.size != size) or (size is None and value.size % 3):
        expected = f"{size} numbers" if size is not None else "rows of 3 numbers"
        raise SceneError(path, f"{key} holds {value.size} numbers, expected {expected}")
    return value.reshape(-1).astype(np.float64)


def read_calibration(path: str | Path) -> CameraCalibration:
    """Read ``calibration_data.xml``; a missing file, unreadable XML or a missing or malformed
    ``camera_matrix`` (or another key of the wrong size) raises SceneError naming the file."""
    path = Path(path)
    mats, numbers = _read_storage(path, "calibration", ("camera_matrix", "dist_coeff", "hand_eye_rotation",
                                                        "hand_eye_translation", "rvecs", "tvecs"),
                                  ("reprojection_error",))
    k = mats["camera_matrix"]
    if k is None or k.shape != (3, 3):
        raise SceneError(path, "camera_matrix missing or not a finite 3x3 matrix")
    dist = mats["dist_coeff"]
    rot = _sized(path, "hand_eye_rotation", mats["hand_eye_rotation"], 9)
    trans = _sized(path, "hand_eye_translation", mats["hand_eye_translation"], 3)
    rvecs = _sized(path, "rvecs", mats["rvecs"], None)
    tvecs = _sized(path, "tvecs", mats["tvecs"], None if rvecs is None else rvecs.size)
    error = numbers["reprojection_error"]
    return CameraCalibration(
        camera_matrix=k.astype(np.float64),
        dist_coeffs=np.zeros(5) if dist is None else dist.reshape(-1).astype(np.float64),
        hand_eye_rotation=np.eye(3) if rot is None else rot.reshape(3, 3),
        hand_eye_translation=np.zeros(3) if trans is None else trans,
        reprojection_error=0.0 if error is None else error,
        rvecs=None if rvecs is None else rvecs.reshape(-1, 3),
        tvecs=None if tvecs is None else tvecs.reshape(-1, 3),
    )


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
    """Read ``stereo_calibration.xml`` (SceneError naming the file for a missing file, a missing key or a
    matrix of the wrong size)."""
    path = Path(path)
    keys = {"stereo_rotation": 9, "stereo_translation": 3, "essential_matrix": 9, "fundamental_matrix": 9}
    mats, numbers = _read_storage(path, "stereo calibration", tuple(keys), ("rms_error",))
    missing = [k for k, v in mats.items() if v is None]
    if missing:
        raise SceneError(path, f"no {missing[0]} in the stereo calibration")
    values = {k: _sized(path, k, mats[k], n) for k, n in keys.items()}
    rms = numbers["rms_error"]
    return StereoCalibration(values["stereo_rotation"].reshape(3, 3), values["stereo_translation"],
                             values["essential_matrix"].reshape(3, 3), values["fundamental_matrix"].reshape(3, 3),
                             0.0 if rms is None else rms)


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
    if path.exists() and not path.is_file():
        raise SceneError(path, "not a regular file (a FIFO, socket or device?)")
    try:
        h = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise SceneError(path, f"unreadable homography ({' '.join(str(exc).split())[:200]})") from exc
    if not isinstance(h, np.ndarray) or h.dtype.kind not in "uif":
        raise SceneError(path, "expected a .npy file of one numeric 3x3 array")
    if h.shape != (3, 3) or not np.isfinite(h).all():
        raise SceneError(path, f"expected a finite 3x3 homography, got shape {h.shape}")
    return h.astype(np.float64)


def registration_homographies(k_hsi: np.ndarray, k_rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H_hsi2rgb, H_rgb2hsi) from intrinsics alone, as the reference computes them (docs/protocol.md, RGB frames)."""
    a_h = k_hsi[1, 1] / k_hsi[0, 0]
    a_r = k_rgb[1, 1] / k_rgb[0, 0]
    s = np.diag([1.0, a_h / a_r, 1.0])
    return k_rgb @ s @ np.linalg.inv(k_hsi), k_hsi @ np.linalg.inv(s) @ np.linalg.inv(k_rgb)
