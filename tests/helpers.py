"""Small datasets written with the package's own writers, and hand-made score maps."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from hykey_lit.data import CameraCalibration, SceneWriter, cube_to_raw_mosaic, write_calibration_folder, write_split
from hykey_lit.synth.trajectories import look_at


def gaussian_blobs(h: int, w: int, centres: np.ndarray, sigma: float) -> torch.Tensor:
    """A (1, 1, h, w) map of Gaussian peaks of height 1 at ``centres`` (N, 2) (x, y), rendered in float64."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    out = np.zeros((h, w))
    for cx, cy in centres:
        out = np.maximum(out, np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * sigma**2)))
    return torch.from_numpy(out).float()[None, None]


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


# -- the HyKey release's checkpoint layout, written the way the reference's training writes it ----------------
SCHEDULER_SOURCE = '''
class WarmupConstantSchedule:
    def __init__(self, optimizer, warmup_steps):
        self.optimizer, self.warmup_steps = optimizer, warmup_steps
'''


def released_state_dict(network: Any) -> dict[str, Any]:
    """A HyKeyNet's weights under the release's module names, spelled out layer by layer as the release's
    checkpoint lists them (written here independently of ``hykey_lit.checkpoints``)."""
    from collections import OrderedDict

    own = network.state_dict()
    out: OrderedDict[str, Any] = OrderedDict()
    bn = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")
    for stage in range(3):
        for unit in range(len(network.stages[stage].units)):
            ours = f"stages.{stage}.units.{unit}"
            theirs = f"encoder_blocks.{stage}.blocks.{unit}.conv"
            for p in ("weight", "bias"):
                out[f"{theirs}.0.{p}"] = own[f"{ours}.conv.{p}"].clone()
            for p in bn:
                out[f"{theirs}.1.{p}"] = own[f"{ours}.bn.{p}"].clone()
    for p in ("weight", "bias"):
        out[f"conv_head.0.{p}"] = own[f"head_conv.{p}"].clone()
    for p in bn:
        out[f"conv_head.1.{p}"] = own[f"head_bn.{p}"].clone()
    for p in ("weight", "bias"):
        out[f"conv_head.3.{p}"] = own[f"out_conv.{p}"].clone()
    return out


def write_released_checkpoint(path: Path, network: Any, epoch: int = 12, top_k: int = 400) -> Path:
    """``torch.save`` of a checkpoint in the release's layout: its keys, its hyper_parameters (the widths as
    c1 c2 c3 dim) and a pickled ``functools.partial`` of ``models.utils.scheduler.WarmupConstantSchedule``
    from a throw-away module that is removed again, so that the file cannot be loaded by plain unpickling."""
    import functools
    import importlib
    import sys
    import tempfile

    import torch

    with tempfile.TemporaryDirectory() as tmp:
        package = Path(tmp) / "models" / "utils"
        package.mkdir(parents=True)
        (Path(tmp) / "models" / "__init__.py").write_text("")
        (package / "__init__.py").write_text("")
        (package / "scheduler.py").write_text(SCHEDULER_SOURCE)
        sys.path.insert(0, tmp)
        try:
            scheduler = importlib.import_module("models.utils.scheduler")
            c1, c2, c3 = (network.stages[i].units[0].conv.out_channels for i in range(3))
            hparams = {"input_channels": 16, "learning_rate": 0.0003, "debug_dir": "debug",
                       "use_identity_homography": False, "im_size": 512, "c1": c1, "c2": c2, "c3": c3,
                       "dim": network.dim, "radius": 2, "top_k": top_k, "scores_th": 0, "n_limit": 5000,
                       "scores_th_eval": 0.2, "n_limit_eval": 5000, "w_pk": 0.5, "w_rp": 1.0, "w_sp": 1.0,
                       "w_ds": 5.0, "w_epi": 0.1, "num_blocks": len(network.stages[0].units), "train_gt_th": 5,
                       "eval_gt_th": 3, "sc_th": 0.1, "temp_det": 0.1, "temp_des": 0.1, "temp_rel": 0.1, "norm": 1,
                       "debug_losses": False, "train_sparse": True,
                       "lr_scheduler": functools.partial(scheduler.WarmupConstantSchedule, warmup_steps=500),
                       "enable_planar": True, "enable_nonplanar": True, "np_min_sim": 0.1, "np_ratio": 1.2,
                       "np_sampson_px": 5.0, "mask_min_avg": 0.01, "mask_max_avg": 0.95, "use_max_pooling": True,
                       "enable_nonplanar_after_epoch": 0}
            ckpt = {"epoch": epoch, "global_step": 1667 * epoch, "pytorch-lightning_version": "2.4.0",
                    "state_dict": released_state_dict(network), "hyper_parameters": hparams,
                    "hparams_name": "kwargs", "loops": {}}
            path.parent.mkdir(parents=True, exist_ok=True)
            torch.save(ckpt, path)
        finally:
            sys.path.remove(tmp)
            for name in ("models.utils.scheduler", "models.utils", "models"):
                sys.modules.pop(name, None)
    return path


def write_released_folder(folder: Path, network: Any, monitors: tuple[float, ...] = (0.41, 0.63, 0.57)) -> Path:
    """``checkpoints/hykey/`` as the release ships it: the model YAML and one checkpoint per monitor value,
    in the nested folders that the ``val/metrics/mean`` monitor's slashes make; returns the best file."""
    import yaml

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "train_hykey.yaml").write_text(yaml.safe_dump({"model": {"model_name": "hykey", "input_channels": 16,
                                                                       "dim": network.dim, "top_k": 400}}))
    files = [write_released_checkpoint(folder / f"hykey-epoch={i:03d}-val" / "metrics" / f"mean={m:.4f}.ckpt",
                                       network, epoch=i) for i, m in enumerate(monitors)]
    return files[max(range(len(monitors)), key=monitors.__getitem__)]


# -- a simulated HyKey release: the dataset root as downloaded, with its configs and checkpoints --------------
RELEASE_TEST = "K4_lap_close_acquisition_2024-08-28_22-43-23"
RELEASE_VAL = "K2_lap_close_acquisition_2024-08-28_21-26-46"
RELEASE_TRAIN = "K1_surg_far_acquisition_2024-08-28_21-02-11"


def write_release(root: Path, network: Any, test_frames: int = 27) -> dict[str, Path]:
    """The release's root at the camera's size: 1088 x 2048 10-bit mosaics, 2048 x 2448 8-bit RGB Bayer frames,
    every calibration file, a ChArUco capture folder the loaders skip, ``configs/test_set.yaml`` /
    ``validation_set.yaml`` (``spectral: acquisition_folders``), ``configs/band_stats.npz`` and
    ``checkpoints/hykey/`` with ``network`` in the release's checkpoint layout. Frames are smooth random cubes
    (no rendering: seconds, not hours)."""
    import shutil
    from importlib import resources

    import yaml

    from hykey_lit.data.formats.rgb import bayer_mosaic
    from hykey_lit.synth.rgb_camera import calibrations, make_rig

    h, w = 272, 512
    k = np.array([[366.0, 0, (w - 1) / 2], [0, 366.0, (h - 1) / 2], [0, 0, 1]])
    rig = make_rig(k, (h, w), rgb_size=(2048, 2448))
    hsi, rgb, stereo = calibrations(rig, (h, w))
    write_calibration_folder(root, hsi, rgb=rgb, stereo=stereo, rgb_to_hsi=rig.registration)
    rng = np.random.default_rng(5)
    for index, (name, frames) in enumerate(((RELEASE_TRAIN, 2), (RELEASE_VAL, 2), (RELEASE_TEST, test_frames))):
        writer = SceneWriter(root / name, hand_eye=rig.hand_eye)
        for i in range(frames):
            angle = 0.02 * i
            pose = look_at_pose(np.array([0.1 * np.sin(angle), 0.01 * index, -0.12 * np.cos(angle)]), np.zeros(3))
            colour = (smooth_cube(rng, 64, 77, lo=0, hi=255)[:3].transpose(1, 2, 0)).astype(np.uint8)
            big = np.ascontiguousarray(np.repeat(np.repeat(colour, 32, 0), 32, 1)[:2048, :2448])
            writer.add_frame(i, cube_to_raw_mosaic(smooth_cube(rng, h, w)), exposure_us=4000, pose=pose,
                             rgb=bayer_mosaic(big), rgb_pose=rig.rgb_pose(pose))
        writer.finish(white=np.full((4 * h, 4 * w), 900, np.uint16), dark=np.full((4 * h, 4 * w), 8, np.uint16),
                      reference_exposure_us=4000)
    (root / "HE_calib_37_37_5_3_DICT_4X4_1000_acquisition_2024-08-28_20-00-00" / "HSI").mkdir(parents=True)
    configs = root / "configs"
    configs.mkdir()
    (configs / "test_set.yaml").write_text(yaml.safe_dump({"spectral": {"acquisition_folders": [RELEASE_TEST]}}))
    (configs / "validation_set.yaml").write_text(yaml.safe_dump({"spectral": {"acquisition_folders": [RELEASE_VAL]}}))
    with resources.as_file(resources.files("hykey_lit.resources").joinpath("band_stats.npz")) as stats:
        shutil.copy(stats, configs / "band_stats.npz")
    best = write_released_folder(root / "checkpoints" / "hykey", network)
    return {"root": root, "checkpoints": root / "checkpoints" / "hykey", "best": best}
