"""Data: scenes on disk, training pairs, the half-and-half DataModule, and writers for the same formats."""

from .formats.bands import PSEUDO_RGB_BANDS, WAVELENGTHS_NM
from .formats.calibration import CameraCalibration, read_calibration, write_calibration
from .formats.demosaic import demosaic, mosaic_from_cube
from .formats.errors import SceneError
from .formats.normalisation import BandStats, load_band_stats, save_band_stats
from .formats.poses import read_poses, relative_pose, write_poses
from .formats.scene import Scene, discover_scenes, open_scene
from .formats.splits import read_split, read_splits
from .formats.writers import SceneWriter, cube_to_raw_mosaic, write_calibration_folder, write_split
from .pairs.datamodule import HyKeyDataModule
from .pairs.datasets import InVivoDataset, PairDataset, RoboticDataset, collate_pairs
from .pairs.homography import WARP_PRESETS, sample_homography, warp_images, warp_points

__all__ = [
    "PSEUDO_RGB_BANDS", "WAVELENGTHS_NM", "WARP_PRESETS", "BandStats", "CameraCalibration", "HyKeyDataModule",
    "InVivoDataset", "PairDataset", "RoboticDataset", "Scene", "SceneError", "SceneWriter", "collate_pairs",
    "cube_to_raw_mosaic", "demosaic", "discover_scenes", "load_band_stats", "mosaic_from_cube", "open_scene",
    "read_calibration", "read_poses", "read_split", "read_splits", "relative_pose", "sample_homography",
    "save_band_stats", "warp_images", "warp_points", "write_calibration", "write_calibration_folder",
    "write_poses", "write_split",
]
