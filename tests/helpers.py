"""Small datasets written with the package's own writers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hykey_lit.data import CameraCalibration, SceneWriter, cube_to_raw_mosaic, write_calibration_folder, write_split
from hykey_lit.synth.trajectories import look_at


def look_at_pose(centre: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera-to-world pose of a camera at ``centre`` looking at ``target`` (OpenCV axes)."""
    return look_at(centre, target, up=np.array([0.0, 0.0, 1.0]))


def smooth_cube(rng: np.random.Generator, h: int, w: int, lo: float = 60, hi: float = 800) -> np.ndarray:
    base = rng.random((16, h // 4 + 2, w // 4 + 2))
    import torch
    import torch.nn.functional as F

    up = F.interpolate(torch.from_numpy(base)[None], size=(h, w), mode="bicubic", align_corners=True)[0].numpy()
    return lo + (hi - lo) * np.clip(up, 0, 1)


def write_scene(root: Path, name: str, n_frames: int = 6, h: int = 32, w: int = 48, poses: bool = True,
                seed: int = 0, exposure: int = 4000, depth: bool = False) -> Path:
    rng = np.random.default_rng(seed)
    writer = SceneWriter(root / name)
    for i in range(n_frames):
        mosaic = cube_to_raw_mosaic(smooth_cube(rng, h, w))
        angle = 0.05 * i
        pose = look_at_pose(np.array([0.1 * np.sin(angle), 0.0, -0.12 * np.cos(angle)]), np.zeros(3)) if poses \
            else None
        writer.add_frame(i, mosaic, exposure_us=exposure, pose=pose,
                         depth=np.full((h, w), 0.12, np.float32) if depth else None)
    white = np.full((4 * h, 4 * w), 900, np.uint16)
    dark = np.full((4 * h, 4 * w), 8, np.uint16)
    return writer.finish(white=white, dark=dark, reference_exposure_us=exposure)


def tiny_intrinsics(h: int = 32, w: int = 48) -> CameraCalibration:
    k = np.array([[1.1 * w, 0, (w - 1) / 2], [0, 1.1 * w, (h - 1) / 2], [0, 0, 1]])
    return CameraCalibration(camera_matrix=k)


def write_dataset(root: Path, robotic: bool = True, n_scenes: int = 3, n_frames: int = 6, h: int = 32,
                  w: int = 48) -> Path:
    """A root with scenes, calibration and train/val/test splits (one scene per split when n_scenes = 3)."""
    root.mkdir(parents=True, exist_ok=True)
    write_calibration_folder(root, tiny_intrinsics(h, w))
    tag = "K" if robotic else "P"
    names = [f"{tag}{i + 1}_lap_close_acquisition_2024-08-28_22-0{i}-00" for i in range(n_scenes)]
    for i, name in enumerate(names):
        write_scene(root, name, n_frames=n_frames, h=h, w=w, poses=robotic, seed=i)
    write_split(root / "splits" / "train.yaml", names[:-2] if n_scenes > 2 else names[:1])
    write_split(root / "splits" / "val.yaml", names[-2:-1])
    write_split(root / "splits" / "test.yaml", names[-1:])
    return root
