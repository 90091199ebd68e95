"""Full-size fake inputs for the benchmarks: smooth random cubes, homographies and relative poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from hykey_lit.data import (
    CameraCalibration,
    SceneWriter,
    cube_to_raw_mosaic,
    sample_homography,
    warp_images,
    write_calibration_folder,
    write_split,
)
from hykey_lit.data.pairs.randomness import rng_for


def smooth_cubes(n: int, h: int, w: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    base = torch.rand(n, 16, h // 8, w // 8, generator=g)
    return (F.interpolate(base, size=(h, w), mode="bicubic", align_corners=True).clamp(0, 1) * 0.7 + 0.15)


def training_batch(batch: int, h: int, w: int, seed: int = 0) -> dict:
    """A collated batch like HyKeyDataModule's: half in-vivo, half robotic (with I2 and pose)."""
    image0 = smooth_cubes(batch, h, w, seed)
    hom = torch.stack([torch.from_numpy(sample_homography(h, w, rng_for(seed, 0, i, 1))) for i in range(batch)]).float()
    image1, inside = warp_images(image0, hom)
    rows2 = torch.arange(batch // 2, batch)
    n2 = len(rows2)
    angle = 0.1
    r = torch.tensor([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]).float()
    k = torch.tensor([[0.715 * w, 0, (w - 1) / 2], [0, 0.715 * w, (h - 1) / 2], [0, 0, 1]])
    return {
        "image0": image0, "image1": image1, "H_01": hom,
        "valid0": torch.ones(batch, 1, h, w, dtype=torch.bool), "valid1": inside,
        "index2": rows2, "image2": smooth_cubes(n2, h, w, seed + 1),
        "valid2": torch.ones(n2, 1, h, w, dtype=torch.bool),
        "K0": k.expand(n2, 3, 3), "K2": k.expand(n2, 3, 3), "R_02": r.expand(n2, 3, 3),
        "t_02": torch.tensor([0.02, 0.0, 0.005]).expand(n2, 3),
        "source": ["invivo"] * (batch - n2) + ["robotic"] * n2,
    }


def write_fake_dataset(root: Path, robotic: bool, scenes: int, frames: int, h: int = 272, w: int = 512) -> Path:
    """Scenes of full-size raw mosaics (4h x 4w uint16) in the real format."""
    k = np.array([[0.715 * w, 0, (w - 1) / 2], [0, 0.715 * w, (h - 1) / 2], [0, 0, 1]])
    write_calibration_folder(root, CameraCalibration(camera_matrix=k))
    names = []
    for s in range(scenes):
        name = f"{'K' if robotic else 'P'}{s + 1}_lap_close_acquisition_2024-01-01_00-00-{s:02d}"
        writer = SceneWriter(root / name)
        cube = smooth_cubes(1, h, w, seed=s)[0].numpy() * 900
        mosaic = cube_to_raw_mosaic(cube)
        for i in range(frames):
            pose = np.eye(4)
            pose[:3, 3] = [0.001 * i, 0.0, 0.0]
            writer.add_frame(i, np.roll(mosaic, 4 * i, axis=1), exposure_us=5000, pose=pose if robotic else None)
        writer.finish(white=np.full_like(mosaic, 900), dark=np.full_like(mosaic, 10), reference_exposure_us=5000)
        names.append(name)
    for split in ("train", "val", "test"):
        write_split(root / "splits" / f"{split}.yaml", names if split == "train" else [])
    return root
