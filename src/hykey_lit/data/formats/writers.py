"""Writers for the on-disk formats, so that tests and the synthetic generator make datasets the readers accept."""

from __future__ import annotations

import io
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import torch
import yaml

from .calibration import (
    HSI_CALIBRATION,
    RGB_CALIBRATION,
    STEREO_CALIBRATION,
    CameraCalibration,
    StereoCalibration,
    write_calibration,
    write_stereo_calibration,
)
from .demosaic import mosaic_from_cube
from .frame_log import write_frame_log
from .poses import pose_quaternions, write_poses
from .rgb import REGISTRATION, REGISTRATION_INVERSE, RGB_FOLDER

MAX_COUNT = 1023  # 10-bit sensor


def save_array(path: Path, array: np.ndarray) -> None:
    """``np.save``, with a full disk reported as the OS says it (numpy's own write says only "65536 requested
    and 28608 written") and naming the file."""
    buffer = io.BytesIO()
    np.save(buffer, array)
    try:
        Path(path).write_bytes(buffer.getbuffer())
    except OSError as err:
        raise OSError(err.errno, err.strerror or str(err), str(path)) from err


def quantise_counts(values: np.ndarray | torch.Tensor) -> np.ndarray:
    """Round to integer counts, clip to the 10-bit range, as uint16 (the real frames' dtype)."""
    array = values.numpy() if isinstance(values, torch.Tensor) else np.asarray(values)
    return np.clip(np.rint(array), 0, MAX_COUNT).astype(np.uint16)


def cube_to_raw_mosaic(cube_counts: np.ndarray | torch.Tensor) -> np.ndarray:
    """(16, h, w) cube in counts -> (4h, 4w) uint16 raw mosaic whose demosaic returns the cube."""
    return quantise_counts(mosaic_from_cube(cube_counts))


def write_calibration_folder(root: str | Path, calibration: CameraCalibration,
                             rgb: CameraCalibration | None = None, stereo: StereoCalibration | None = None,
                             rgb_to_hsi: np.ndarray | None = None) -> Path:
    """``<root>/calibration/``: ``HSI/calibration_data.xml`` and, for a dataset with the RGB camera, as the
    release has them, ``RGB/calibration_data.xml``, ``stereo_calibration.xml`` and
    ``homographies/H_rgb2hsi.npy`` / ``H_hsi2rgb.npy`` (float64). Returns the HSI file."""
    folder = Path(root) / "calibration"
    write_calibration(folder / HSI_CALIBRATION, calibration)
    if rgb is not None:
        write_calibration(folder / RGB_CALIBRATION, rgb)
    if stereo is not None:
        write_stereo_calibration(folder / STEREO_CALIBRATION, stereo)
    if rgb_to_hsi is not None:
        (folder / REGISTRATION).parent.mkdir(parents=True, exist_ok=True)
        save_array(folder / REGISTRATION, np.asarray(rgb_to_hsi, dtype=np.float64))
        save_array(folder / REGISTRATION_INVERSE, np.linalg.inv(np.asarray(rgb_to_hsi, dtype=np.float64)))
    return folder / HSI_CALIBRATION


class SceneWriter:
    """Write one scene folder frame by frame.

    >>> writer = SceneWriter(root / "K9_lap_close_acquisition_2024-01-01_00-00-00")
    >>> writer.add_frame(0, mosaic, exposure_us=5000, pose=cam_to_world, depth=depth)
    >>> writer.finish(white=white_mosaic, dark=dark_mosaic, reference_exposure_us=5000)
    """

    def __init__(self, path: str | Path, hand_eye: np.ndarray | None = None) -> None:
        """``hand_eye``: the 4x4 camera-to-gripper transform; the frame log's ``link_*`` columns then hold the
        gripper's pose, as the robot logs it (default: the camera's own pose)."""
        self.path = Path(path)
        (self.path / "HSI").mkdir(parents=True, exist_ok=True)
        self._log: list[dict[str, float]] = []
        self._poses: dict[int, np.ndarray] = {}
        self._rgb_poses: dict[int, np.ndarray] = {}
        self._camera_to_gripper = np.eye(4) if hand_eye is None else np.asarray(hand_eye, dtype=np.float64)

    def add_frame(self, frame_id: int, frame: np.ndarray, exposure_us: float | None = None,
                  pose: np.ndarray | None = None, depth: np.ndarray | None = None, rgb: np.ndarray | None = None,
                  rgb_pose: np.ndarray | None = None) -> None:
        """One HSI frame (a raw mosaic or a cube) and what goes with it; ``rgb`` is the RGB camera's raw 8-bit
        Bayer frame (``RGB/``), ``rgb_pose`` its camera-to-world pose (``rgb_poses.csv``)."""
        save_array(self.path / "HSI" / f"{frame_id:08d}.npy", frame)
        if exposure_us is not None:
            row: dict[str, float] = {"frame_id": frame_id, "camera_exposure_hsi": exposure_us}
            if rgb is not None:
                row["camera_exposure_rgb"] = exposure_us
            if pose is not None:
                gripper = np.asarray(pose, dtype=np.float64) @ np.linalg.inv(self._camera_to_gripper)
                w, x, y, z = pose_quaternions(gripper[None])[0]
                row.update({f"link_position_{a}": float(v) for a, v in zip("xyz", gripper[:3, 3])})
                row.update({"link_orientation_x": x, "link_orientation_y": y, "link_orientation_z": z,
                            "link_orientation_w": w})
            self._log.append(row)
        if pose is not None:
            self._poses[frame_id] = np.asarray(pose, dtype=np.float64)
        if depth is not None:
            (self.path / "depth").mkdir(exist_ok=True)
            save_array(self.path / "depth" / f"{frame_id:08d}.npy", depth.astype(np.float32))
        if rgb is not None:
            (self.path / RGB_FOLDER).mkdir(exist_ok=True)
            save_array(self.path / RGB_FOLDER / f"{frame_id:08d}.npy", np.asarray(rgb, dtype=np.uint8))
        if rgb_pose is not None:
            self._rgb_poses[frame_id] = np.asarray(rgb_pose, dtype=np.float64)

    def finish(self, white: np.ndarray | None = None, dark: np.ndarray | None = None,
               reference_exposure_us: int = 0) -> Path:
        """Write the frame log, the poses (if any) and the references (if given)."""
        if self._log:
            write_frame_log(self.path / "frame_log.csv", self._log)
        if self._poses:
            write_poses(self.path / "hsi_poses.csv", self._poses)
        if self._rgb_poses:
            write_poses(self.path / "rgb_poses.csv", self._rgb_poses)
        if white is not None:
            save_array(self.path / f"white_{int(reference_exposure_us)}_ref.npy", white)
        if dark is not None:
            save_array(self.path / f"dark_{int(reference_exposure_us)}_ref.npy", dark)
        return self.path


def write_split(path: str | Path, scenes: Iterable[str]) -> Path:
    """A split file: a YAML list of scene folder names."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(sorted(scenes)))
    return path
