"""open_scene: reading the robotic and in-vivo formats, and a SceneError for every user mistake."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from helpers import write_dataset, write_scene
from hykey_lit.data import SceneError, discover_scenes, open_scene, read_poses, relative_pose
from hykey_lit.data.formats.poses import write_poses

SCENE = "K1_lap_close_acquisition_2024-08-28_22-00-00"


@pytest.fixture()
def robotic_root(tmp_path: Path) -> Path:
    return write_dataset(tmp_path / "robotic", robotic=True, n_scenes=3, n_frames=5)


def test_open_robotic_scene(robotic_root: Path) -> None:
    scene = open_scene(robotic_root / SCENE)
    assert scene.name == SCENE and scene.kind == "robotic" and len(scene) == 5
    assert scene.frame_ids == [0, 1, 2, 3, 4]
    cube = scene.cube(0)
    assert cube.shape == (16, 32, 48) and cube.dtype == torch.float32
    assert cube.min() >= 0 and cube.max() <= 1
    assert scene.K.shape == (3, 3) and scene.pose(2).shape == (4, 4)
    assert discover_scenes(robotic_root) == sorted(p for p in robotic_root.iterdir() if "acquisition" in p.name)


def test_open_invivo_scene_without_poses_or_rgb(tmp_path: Path) -> None:
    root = write_dataset(tmp_path / "invivo", robotic=False, n_scenes=3, n_frames=3)
    name = sorted(p.name for p in discover_scenes(root))[0]
    scene = open_scene(root / name)
    assert scene.kind == "invivo" and scene.pose(0) is None and not scene.has_poses
    assert scene.cube(1).shape == (16, 32, 48)


def test_invivo_demosaiced_cubes_and_no_references(tmp_path: Path) -> None:
    scene_dir = tmp_path / "P9_acquisition_x"
    (scene_dir / "HSI").mkdir(parents=True)
    for i in range(2):
        np.save(scene_dir / "HSI" / f"{i:08d}.npy",
                np.random.default_rng(i).uniform(100, 900, (20, 30, 16)).astype(np.float32))
    scene = open_scene(scene_dir)
    assert scene.cube(0).shape == (16, 20, 30) and scene.K is None


def test_normalisation_uses_the_published_raw_stats(robotic_root: Path) -> None:
    scene = open_scene(robotic_root / SCENE)
    raw = scene.raw_cube(0)
    lo = torch.tensor([11, 11, 11, 11, 10, 11, 11, 11, 11, 11, 11, 11, 11, 11, 12, 13.0]).view(16, 1, 1)
    hi = torch.tensor([504, 577, 605, 674, 702, 761, 793, 788, 728, 747, 762, 806, 869, 917, 1020, 1023.0])
    expected = ((raw - lo) / (hi.view(16, 1, 1) - lo)).clamp(0, 1)
    assert torch.allclose(scene.cube(0), expected, atol=1e-6)


def test_radiometric_calibration(robotic_root: Path) -> None:
    from hykey_lit.data import BandStats

    identity = BandStats(np.zeros(16), np.ones(16))
    scene = open_scene(robotic_root / SCENE, radiometric=True, band_stats=identity)
    reflectance = scene.cube(0)
    raw = scene.raw_cube(0)
    assert torch.allclose(raw, reflectance)
    # white 900 and dark 8 counts at the same exposure as the frames: R = (I - 8) / 892
    counts = open_scene(robotic_root / SCENE).raw_cube(0)
    assert torch.allclose(reflectance, ((counts - 8) / 892).clamp(0, 1), atol=1e-4)


def test_relative_pose_maps_camera0_points_to_camera2() -> None:
    rng = np.random.default_rng(0)
    from helpers import look_at_pose

    t0 = look_at_pose(np.array([0.1, -0.05, -0.2]), np.zeros(3))
    t2 = look_at_pose(np.array([-0.08, 0.02, -0.15]), np.array([0.01, 0.0, 0.02]))
    world = rng.normal(size=(10, 3)) * 0.02
    cam0 = (world - t0[:3, 3]) @ t0[:3, :3]  # X_c = R^T (X_w - C)
    cam2 = (world - t2[:3, 3]) @ t2[:3, :3]
    r, t = relative_pose(t0, t2)
    assert np.allclose(cam0 @ r.T + t, cam2, atol=1e-12)


def test_pose_file_round_trip(tmp_path: Path) -> None:
    from helpers import look_at_pose

    poses = {i: look_at_pose(np.array([0.1 * i, 0.2, -0.3]), np.zeros(3)) for i in range(4)}
    write_poses(tmp_path / "hsi_poses.csv", poses)
    back = read_poses(tmp_path / "hsi_poses.csv")
    for i in poses:
        assert np.allclose(back[i], poses[i], atol=1e-8)


# -- every user mistake is a SceneError naming the file ---------------------------------------------------
def _break(scene: Path, how: str) -> str:
    """Damage a scene; return the file name the error must name."""
    if how == "missing_white":
        next(scene.glob("white_*.npy")).unlink()
        return "white"
    if how == "extra_dark":
        shutil.copy(next(scene.glob("dark_*.npy")), scene / "dark_4000_second.npy")
        return "dark_4000_second.npy"
    if how == "exposure_mismatch":
        dark = next(scene.glob("dark_*.npy"))
        dark.rename(scene / "dark_5000_ref.npy")
        return "dark_5000_ref.npy"
    if how == "wrong_shape":
        np.save(scene / "HSI" / "00000002.npy", np.zeros((64, 64), np.uint16))
        return "00000002.npy"
    if how == "wrong_dtype":
        np.save(scene / "HSI" / "00000002.npy", np.zeros((128, 192), dtype=np.complex64))
        return "00000002.npy"
    if how == "unreadable":
        (scene / "HSI" / "00000003.npy").write_bytes(b"not a numpy file")
        return "00000003.npy"
    if how == "nan":
        frame = np.full((128, 192), 300.0, np.float32)
        frame[5, 5] = np.nan
        np.save(scene / "HSI" / "00000001.npy", frame)
        return "00000001.npy"
    if how == "missing_pose":
        lines = (scene / "hsi_poses.csv").read_text().splitlines()
        (scene / "hsi_poses.csv").write_text("\n".join(lines[:-1]) + "\n")
        return "hsi_poses.csv"
    if how == "malformed_xml":
        (scene.parent / "calibration" / "HSI" / "calibration_data.xml").write_text("<opencv_storage><camera_")
        return "calibration_data.xml"
    if how == "missing_frame_log":
        (scene / "frame_log.csv").unlink()
        return "frame_log.csv"
    if how == "bad_frame_name":
        np.save(scene / "HSI" / "frame7.npy", np.zeros((128, 192), np.uint16))
        return "frame7.npy"
    raise AssertionError(how)


@pytest.mark.parametrize("how", ["missing_white", "extra_dark", "exposure_mismatch", "wrong_shape", "wrong_dtype",
                                 "unreadable", "nan", "missing_pose", "malformed_xml", "missing_frame_log",
                                 "bad_frame_name"])
def test_scene_errors_name_the_file(robotic_root: Path, how: str) -> None:
    scene_dir = robotic_root / SCENE
    name = _break(scene_dir, how)
    with pytest.raises(SceneError) as info:
        open_scene(scene_dir)
    assert name in str(info.value), str(info.value)
    assert SCENE in str(info.value) or "calibration" in str(info.value)


def test_corrupt_frame_found_later_raises_scene_error(robotic_root: Path) -> None:
    scene_dir = robotic_root / SCENE
    scene = open_scene(scene_dir, check_values=False)
    frame = np.full((128, 192), 300.0, np.float32)
    frame[0, 0] = np.nan
    np.save(scene_dir / "HSI" / "00000004.npy", frame)
    with pytest.raises(SceneError, match="00000004.npy.*NaN"):
        scene.cube(4)


def test_nan_found_at_open_unless_deferred(robotic_root: Path) -> None:
    scene_dir = robotic_root / SCENE
    _break(scene_dir, "nan")
    open_scene(scene_dir, check_values=False)  # header checks pass; values checked when read
    with pytest.raises(SceneError, match="NaN"):
        open_scene(scene_dir, check_values=True)


def test_missing_depth_map_for_a_frame(tmp_path: Path) -> None:
    from helpers import tiny_intrinsics
    from hykey_lit.data import write_calibration_folder

    write_calibration_folder(tmp_path, tiny_intrinsics())
    scene_dir = write_scene(tmp_path, SCENE, n_frames=3, depth=True)
    assert open_scene(scene_dir).depth(1).shape == (32, 48)
    (scene_dir / "depth" / "00000001.npy").unlink()
    with pytest.raises(SceneError, match="depth"):
        open_scene(scene_dir)


# -- certainly wrong data is refused, naming the file (issue: nothing wrong goes through silently) -------------
def _calibration(scene: Path, k: list) -> Path:
    from hykey_lit.data import CameraCalibration, write_calibration

    path = scene.parent / "calibration" / "HSI" / "calibration_data.xml"
    write_calibration(path, CameraCalibration(camera_matrix=np.array(k, dtype=np.float64)))
    return path


def _frame(scene: Path, values: np.ndarray, name: str = "00000002.npy") -> None:
    np.save(scene / "HSI" / name, values)


def _swap_references(scene: Path) -> None:
    white, dark = next(scene.glob("white_*.npy")), next(scene.glob("dark_*.npy"))
    white_frame, dark_frame = np.load(white), np.load(dark)
    np.save(white, dark_frame)
    np.save(dark, white_frame)


def _fifo_frame(scene: Path) -> None:
    import os

    (scene / "HSI" / "00000002.npy").unlink()
    os.mkfifo(scene / "HSI" / "00000002.npy")  # reading it would block forever


MOSAIC_SHAPE = (128, 192)
REFUSALS = {
    "singular_K": (lambda s: _calibration(s, [[50, 0, 20], [0, 50, 15], [0, 0, 0]]), "calibration_data.xml",
                   "singular"),
    "negative_focal": (lambda s: _calibration(s, [[-50, 0, 20], [0, 50, 15], [0, 0, 1]]), "calibration_data.xml",
                       "fx and fy must be > 0"),
    "mosaic_intrinsics": (lambda s: _calibration(s, [[200, 0, 126], [0, 200, 60], [0, 0, 1]]),
                          "calibration_data.xml", "principal point .* outside the 48x32 cube"),
    "swapped_references": (lambda s: _swap_references(s), "white_", "swapped"),
    "zero_white": (lambda s: np.save(next(s.glob("white_*.npy")), np.zeros(MOSAIC_SHAPE, np.uint16)), "white_",
                   "all-zero"),
    "zero_exposure": (lambda s: next(s.glob("white_*.npy")).rename(s / "white_0_ref.npy")
                      and next(s.glob("dark_*.npy")).rename(s / "dark_0_ref.npy"), "white_0_ref.npy", "must be > 0"),
    "all_zero_frame": (lambda s: _frame(s, np.zeros(MOSAIC_SHAPE, np.uint16)), "00000002.npy", "all-zero"),
    "uint8_frame": (lambda s: _frame(s, np.full(MOSAIC_SHAPE, 100, np.uint8)), "00000002.npy", "uint8"),
    "negative_frame": (lambda s: _frame(s, np.full(MOSAIC_SHAPE, -3.0, np.float32)), "00000002.npy", "negative"),
    "twelve_bit_frame": (lambda s: _frame(s, np.full(MOSAIC_SHAPE, 3000, np.uint16)), "00000002.npy",
                         "above 10 bits"),
    "reflectance_frame": (lambda s: _frame(s, np.full(MOSAIC_SHAPE, 0.4, np.float32)), "00000002.npy",
                          "reflectance or normalised"),
    "duplicate_log_row": (lambda s: (s / "frame_log.csv").write_text(
        (s / "frame_log.csv").read_text() + (s / "frame_log.csv").read_text().splitlines()[1] + "\n"),
        "frame_log.csv", "appears twice"),
    "upper_case_extension": (lambda s: (s / "HSI" / "00000004.npy").rename(s / "HSI" / "00000004.NPY"),
                             "00000004.NPY", "lower-case .npy"),
    "npz_as_npy": (lambda s: np.savez(s / "HSI" / "00000002.npz", a=np.ones(3))
                   or (s / "HSI" / "00000002.npz").rename(s / "HSI" / "00000002.npy"), "00000002.npy", ".npz archive"),
    "fifo_frame": (lambda s: _fifo_frame(s), "00000002.npy", "not a regular file"),
}


@pytest.mark.parametrize("how", sorted(REFUSALS))
def test_certainly_wrong_data_is_refused_naming_the_file(robotic_root: Path, how: str) -> None:
    scene_dir = robotic_root / SCENE
    damage, name, message = REFUSALS[how]
    damage(scene_dir)
    with pytest.raises(SceneError, match=message) as info:
        open_scene(scene_dir)
    assert name in str(info.value), str(info.value)


def test_band_stats_with_lo_above_hi_are_refused(tmp_path: Path) -> None:
    from hykey_lit.data import BandStats, load_band_stats, save_band_stats

    lo, hi = np.full(16, 10.0), np.full(16, 500.0)
    hi[3] = 5.0
    save_band_stats(tmp_path / "stats.npz", raw=BandStats(lo, hi))
    with pytest.raises(SceneError, match="stats.npz.*lo >= hi for 1 band.*band 3"):
        load_band_stats(tmp_path / "stats.npz")


def test_unreadable_split_and_calibration_files_name_the_file(robotic_root: Path) -> None:
    import os

    from hykey_lit.data import read_split

    if os.geteuid() == 0:  # root reads anything: make the files unreadable another way
        split = robotic_root / "splits" / "test.yaml"
        split.unlink()
        split.mkdir()
        with pytest.raises(SceneError, match="test.yaml"):
            read_split(split)
    else:
        split = robotic_root / "splits" / "test.yaml"
        split.chmod(0)
        with pytest.raises(SceneError, match="test.yaml: unreadable"):
            read_split(split)
    (robotic_root / "splits" / "empty.yaml").write_text("")
    assert read_split(robotic_root / "splits" / "empty.yaml") == []  # an empty split file is an empty split


def test_saturated_and_motionless_scenes_are_warned_about_once(robotic_root: Path) -> None:
    from hykey_lit.data.formats.poses import read_poses, write_poses

    scene_dir = robotic_root / SCENE
    frame = np.full(MOSAIC_SHAPE, 1023, np.uint16)
    frame[:, :100] = 400  # 48% saturated
    _frame(scene_dir, frame)
    poses = read_poses(scene_dir / "hsi_poses.csv")
    first = next(iter(poses.values()))
    write_poses(scene_dir / "hsi_poses.csv", {k: first for k in poses})
    with pytest.warns(UserWarning) as record:
        open_scene(scene_dir)
    messages = [str(w.message) for w in record]
    assert any("00000002.npy" in m and "saturated" in m for m in messages)
    assert any("hsi_poses.csv" in m and "never moves" in m for m in messages)


def test_saturated_frames_and_bad_depth_maps_are_refused(tmp_path: Path) -> None:
    root = tmp_path / "data"
    write_dataset(root, robotic=True, n_scenes=3, n_frames=4)
    scene_dir = root / SCENE
    _frame(scene_dir, np.full(MOSAIC_SHAPE, 1023, np.uint16))
    with pytest.raises(SceneError, match="00000002.npy: every pixel is saturated"):
        open_scene(scene_dir)
    scene = write_scene(tmp_path / "depth", "K9_acquisition_x", n_frames=3, depth=True)
    np.save(scene / "depth" / "00000001.npy", np.zeros((10, 10), np.float32))
    with pytest.raises(SceneError, match=r"depth/00000001.npy: depth map of shape \(10, 10\)"):
        open_scene(scene, kind="invivo")
    nan = np.full((32, 48), 0.12, np.float32)
    nan[3, 3] = np.nan
    np.save(scene / "depth" / "00000001.npy", nan)
    with pytest.raises(SceneError, match="00000001.npy: 1 NaN or infinite"):
        open_scene(scene, kind="invivo")
