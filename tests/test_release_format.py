"""The synthetic data in the HyKey release's whole scene format: every file and key of the release's layout,
the RGB camera's Bayer frames demosaiced and registered as the release does, and its calibration consistent
with the poses."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from hykey_lit.data import open_scene
from hykey_lit.data.formats.rgb import bayer_mosaic, debayer
from hykey_lit.synth.generate import PRESETS, _Organ, write_scene
from hykey_lit.synth.render import intrinsics
from hykey_lit.synth.rgb_camera import make_rig

CALIBRATION_KEYS = ("reprojection_error", "camera_matrix", "dist_coeff", "rvecs", "tvecs", "hand_eye_rotation",
                    "hand_eye_translation")
STEREO_KEYS = ("stereo_rotation", "stereo_translation", "essential_matrix", "fundamental_matrix", "rms_error")
FRAME_LOG_KEYS = ("frame_id", "camera_exposure_hsi", "link_position_x", "link_position_y", "link_position_z",
                  "link_orientation_x", "link_orientation_y", "link_orientation_z", "link_orientation_w")
POSE_KEYS = ("frame_id", "link_position_x", "link_position_y", "link_position_z", "link_orientation_w",
             "link_orientation_x", "link_orientation_y", "link_orientation_z", "transformation_matrix")


def _xml(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        out = {}
        for key in keys:
            node = fs.getNode(key)
            assert not node.empty(), f"{path.name}: no {key}"
            out[key] = node.real() if node.isReal() else node.mat()
        return out
    finally:
        fs.release()


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _matrix(row: dict[str, str]) -> np.ndarray:
    """A pose row as 4x4: the scalar-first quaternion read with the standard formula (independent of kornia)."""
    w, x, y, z = (float(row[f"link_orientation_{a}"]) for a in "wxyz")
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = r, [float(row[f"link_position_{a}"]) for a in "xyz"]
    return out


def test_every_file_and_key_of_the_release_layout_is_written(tiny_data: dict) -> None:
    root = Path(tiny_data["robotic"])
    calib = root / "calibration"
    hsi = _xml(calib / "HSI" / "calibration_data.xml", CALIBRATION_KEYS)
    rgb = _xml(calib / "RGB" / "calibration_data.xml", CALIBRATION_KEYS)
    stereo = _xml(calib / "stereo_calibration.xml", STEREO_KEYS)
    assert hsi["rvecs"].shape[1] == 3 and hsi["rvecs"].shape == hsi["tvecs"].shape and hsi["dist_coeff"].shape == (1, 5)
    h_hsi2rgb = np.load(calib / "homographies" / "H_hsi2rgb.npy")
    h_rgb2hsi = np.load(calib / "homographies" / "H_rgb2hsi.npy")
    assert h_hsi2rgb.dtype == np.float64 and h_hsi2rgb.shape == (3, 3) and h_rgb2hsi.shape == (3, 3)
    # the release's registration from intrinsics alone: S = diag(1, a_h / a_r, 1), a = fy / fx
    k_h, k_r = hsi["camera_matrix"], rgb["camera_matrix"]
    s = np.diag([1.0, (k_h[1, 1] / k_h[0, 0]) / (k_r[1, 1] / k_r[0, 0]), 1.0])
    np.testing.assert_allclose(h_hsi2rgb, k_r @ s @ np.linalg.inv(k_h), rtol=1e-12)
    np.testing.assert_allclose(h_rgb2hsi @ h_hsi2rgb, np.eye(3), atol=1e-12)
    # E = [t]x R and F = K_hsi^-T E K_rgb^-1 of the stereo pair (RGB to HSI)
    t = stereo["stereo_translation"].reshape(3)
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    np.testing.assert_allclose(stereo["essential_matrix"], tx @ stereo["stereo_rotation"], atol=1e-15)
    np.testing.assert_allclose(stereo["fundamental_matrix"],
                               np.linalg.inv(k_h).T @ stereo["essential_matrix"] @ np.linalg.inv(k_r), atol=1e-15)
    scenes = sorted(p for p in root.iterdir() if "acquisition" in p.name and "HE" not in p.name)
    assert scenes
    hand_eye = np.eye(4)
    hand_eye[:3, :3], hand_eye[:3, 3] = hsi["hand_eye_rotation"], hsi["hand_eye_translation"].reshape(3)
    for scene in scenes:
        hsi_frames = sorted(f.name for f in (scene / "HSI").glob("*.npy"))
        assert hsi_frames and sorted(f.name for f in (scene / "RGB").glob("*.npy")) == hsi_frames, scene.name
        whites, darks = sorted(scene.glob("white_*.npy")), sorted(scene.glob("dark_*.npy"))
        assert len(whites) == len(darks) == 1
        assert whites[0].stem.split("_")[1] == darks[0].stem.split("_")[1] and whites[0].stem.split("_")[1].isdigit()
        log = _rows(scene / "frame_log.csv")
        assert set(FRAME_LOG_KEYS) <= set(log[0]) and len(log) == len(hsi_frames)
        poses, rgb_poses = _rows(scene / "hsi_poses.csv"), _rows(scene / "rgb_poses.csv")
        assert list(poses[0]) == list(POSE_KEYS) and list(rgb_poses[0]) == list(POSE_KEYS)
        assert [int(r["frame_id"]) for r in poses] == list(range(len(hsi_frames)))
        raw = np.load(scene / "RGB" / hsi_frames[0])
        assert raw.dtype == np.uint8 and raw.ndim == 2
        for pose_row, rgb_row, log_row in zip(poses, rgb_poses, log):
            camera = _matrix(pose_row)
            # rgb_poses: the RGB camera, X_hsi = R X_rgb + t from the stereo calibration
            rgb_to_hsi = np.eye(4)
            rgb_to_hsi[:3, :3], rgb_to_hsi[:3, 3] = stereo["stereo_rotation"], t
            np.testing.assert_allclose(_matrix(rgb_row), camera @ rgb_to_hsi, atol=1e-8)
            # the frame log holds the gripper: T_cam->base = (T_gripper->cam T_base->gripper)^-1
            gripper = _matrix(log_row)
            np.testing.assert_allclose(gripper @ hand_eye, camera, atol=1e-8)


def test_bayer_frames_decode_as_the_release_demosaics_them() -> None:
    rng = np.random.default_rng(0)
    flat = np.broadcast_to(np.array([200, 120, 40], np.uint8), (12, 16, 3)).copy()
    np.testing.assert_allclose(debayer(bayer_mosaic(flat))[2:-2, 2:-2], flat[2:-2, 2:-2] / 255, atol=1e-7)
    smooth = cv2.GaussianBlur(rng.integers(0, 256, (40, 48, 3)).astype(np.float32), (0, 0), 4)
    image = np.clip(smooth * 2 - 128, 0, 255).astype(np.uint8)
    decoded = debayer(bayer_mosaic(image)) * 255
    assert np.abs(decoded[3:-3, 3:-3] - image[3:-3, 3:-3]).mean() < 2.0
    # the channels swapped (the other Bayer convention) would decode a different image
    assert np.abs(debayer(bayer_mosaic(image[..., ::-1].copy()))[3:-3, 3:-3] * 255
                  - image[3:-3, 3:-3]).mean() > 10


def _shift(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sub-pixel translation of ``b`` against ``a`` (phase correlation of their normalised grey levels)."""
    window = cv2.createHanningWindow(a.shape[::-1], cv2.CV_64F)
    norm = [(x - x.mean()) / (x.std() + 1e-9) for x in (a, b)]
    return np.array(cv2.phaseCorrelate(norm[0], norm[1], window)[0])


@pytest.mark.parametrize(("baseline", "expect"), [(0.0, "exact"), (0.008, "parallax")])
def test_the_registered_rgb_frame_lies_on_the_cube_up_to_the_stereo_parallax(tmp_path: Path, baseline: float,
                                                                            expect: str) -> None:
    """Rendered through a co-centred RGB camera, the registered frame is the cube's view (the intrinsics-only
    homography is then exact); an 8 mm baseline leaves f b / Z px of parallax along x (3.3 px here; 3.5 px
    measured)."""
    preset = PRESETS["tiny"]
    spec = preset.robotic[0]
    k = intrinsics(preset.height, preset.width)
    organ = _Organ(spec.kind, 5, preset.texture, breathing=0.0)
    rig = make_rig(k, (preset.height, preset.width), baseline=baseline)
    from hykey_lit.data import CameraCalibration, write_calibration_folder

    write_calibration_folder(tmp_path, CameraCalibration(camera_matrix=k), rgb_to_hsi=rig.registration)
    path = write_scene(tmp_path, spec, 0, organ, preset, seed=0, with_poses=True, noise=False, rig=rig)
    scene = open_scene(path)
    i = 3
    grey_rgb = scene.rgb(i).mean(0).numpy().astype(np.float64)
    grey_cube = torch.from_numpy(scene.cube(i).numpy()[[15, 8, 0]]).mean(0).numpy().astype(np.float64)
    inner = (slice(8, -8), slice(8, -8))
    shift = _shift(grey_cube[inner], grey_rgb[inner])
    depth = scene.depth(i)
    parallax = k[0, 0] * baseline / np.median(depth[depth > 0])
    if expect == "exact":  # measured (-0.12, -0.13) px: the two cameras' demosaicings shift by a little each
        assert np.abs(shift).max() < 0.2, shift
    else:
        assert parallax > 2.0 and abs(abs(shift[0]) - parallax) < 0.5 and abs(shift[1]) < 0.3, (shift, parallax)
