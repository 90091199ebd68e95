"""Synthetic data: self-consistent geometry, the mosaic path, the physics, determinism, and the loaders."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import torch
from kornia.filters import gaussian_blur2d

from hykey_lit.data import HyKeyDataModule, demosaic, discover_scenes, mosaic_from_cube, open_scene
from hykey_lit.spectra import band_integrals, load_tables
from hykey_lit.synth import generate
from hykey_lit.synth.render import DARK_LEVEL, Lighting, intrinsics, render, sensor_counts
from hykey_lit.synth.surface import HeightMap, Surface
from hykey_lit.synth.tissue import make_textures, reflectance_spectra
from hykey_lit.synth.trajectories import look_at


def project(k: np.ndarray, cam_to_world: np.ndarray, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cam = (world - cam_to_world[:3, 3]) @ cam_to_world[:3, :3]
    uv = cam @ k.T
    return uv[:, :2] / uv[:, 2:], cam[:, 2]


def test_frame_pair_reprojects_within_half_a_pixel(tiny_data: dict) -> None:
    scene = open_scene(sorted(discover_scenes(tiny_data["robotic"]))[0])
    k = scene.K
    a, b = 0, 3
    depth_a, depth_b = scene.depth(a), scene.depth(b)
    pose_a, pose_b = scene.pose(a), scene.pose(b)
    h, w = depth_a.shape
    v, u = np.mgrid[2 : h - 2, 2 : w - 2]
    z = depth_a[v, u]
    keep = z > 0
    pix = np.stack([u[keep], v[keep], np.ones(keep.sum())], axis=1).astype(np.float64)
    cam_a = pix @ np.linalg.inv(k).T * z[keep, None]
    world = cam_a @ pose_a[:3, :3].T + pose_a[:3, 3]
    uv_b, z_b = project(k, pose_b, world)
    inside = (uv_b[:, 0] > 1) & (uv_b[:, 0] < w - 2) & (uv_b[:, 1] > 1) & (uv_b[:, 1] < h - 2)
    # a point is visible in b when b's depth there agrees with its own depth (not occluded)
    ui, vi = np.round(uv_b[inside]).astype(int).T
    visible = np.abs(depth_b[vi, ui] - z_b[inside]) < 2e-3
    assert visible.mean() > 0.5
    # now the other way: b's depth at the projected location, unprojected, must land on the same world point;
    # reprojected into a, that is within 0.5 px of the pixel we started from
    pts = uv_b[inside][visible]
    zb = torch.nn.functional.grid_sample(
        torch.from_numpy(depth_b)[None, None].double(),
        torch.from_numpy(np.stack([pts[:, 0] / (w - 1) * 2 - 1, pts[:, 1] / (h - 1) * 2 - 1], -1))[None, None],
        align_corners=True)[0, 0, 0].numpy()
    good = zb > 0
    cam_b = np.concatenate([pts, np.ones((len(pts), 1))], 1) @ np.linalg.inv(k).T * zb[:, None]
    world_b = cam_b @ pose_b[:3, :3].T + pose_b[:3, 3]
    uv_a, _ = project(k, pose_a, world_b)
    error = np.linalg.norm(uv_a - pix[inside][visible][:, :2], axis=1)[good]
    assert np.median(error) < 0.1 and np.percentile(error, 90) < 0.5


def test_written_mosaic_demosaics_back_to_the_rendered_cube() -> None:
    rng = np.random.default_rng(0)
    surface = Surface.random("kidney", rng)
    textures = make_textures(surface, rng, size=128)
    lighting = Lighting("lap", "kinoton_75p_xenon", specular=0.0)
    h, w = 96, 128
    k = intrinsics(h, w)
    pose = look_at(np.array([0.02, 0.01, 0.14]), np.array([0.0, 0.0, 0.01]))
    # a smooth texture (and the centre, away from the field stop's edge), so that what remains is the
    # encoding's own geometry and rounding, not the bilinear interpolation of sharp edges
    texture = gaussian_blur2d(textures.appearance(lighting.illuminant)[0], (13, 13), (3.0, 3.0))
    frame = render(HeightMap(surface, resolution=512), texture, torch.from_numpy(textures.labels), k, pose,
                   (h, w), lighting)
    gain = 600.0 / float(frame.signal.max())
    mosaic = sensor_counts(mosaic_from_cube(frame.signal), gain, rng, noise=False)
    assert mosaic.dtype == np.uint16 and mosaic.shape == (4 * h, 4 * w)
    back = demosaic(mosaic)
    expected = (frame.signal * gain + DARK_LEVEL).clamp(0, 1023)
    # away from the organ's silhouette, where bilinear interpolation of a step is not exact
    depth = frame.depth[None, None]
    step = torch.nn.functional.max_pool2d((depth[..., :, 1:] - depth[..., :, :-1]).abs()[..., :-1, :]
                                          + (depth[..., 1:, :] - depth[..., :-1, :]).abs()[..., :, :-1], 7, 1, 3)
    smooth = torch.zeros(h, w, dtype=torch.bool)
    smooth[:-1, :-1] = step[0, 0] < 1e-3
    smooth[:16], smooth[-16:], smooth[:, :20], smooth[:, -20:] = False, False, False, False
    error = (back - expected)[:, smooth].abs().mean()
    # rounding and interpolation only: far below what a one-pixel misregistration of the bands would give
    shifted = (expected[:, 1:, 1:] - expected[:, 1:, :-1])[:, smooth[1:, 1:]].abs().mean()
    assert smooth.sum() > 0.2 * h * w
    assert error < 0.2 * shifted and error < 1.5


def test_constant_plane_under_uniform_light_gives_its_reflectance() -> None:
    flat = Surface("kidney", (0.0, 0.0), (1e-3, 1e-3), 0.0, 0.0)
    size = 64
    composition = np.zeros((5, size, size))
    composition[:] = np.array([0.04, 0.7, 0.1, 0.7, 0.0])[:, None, None]
    from hykey_lit.synth.tissue import TissueTextures

    textures = TissueTextures(composition, np.zeros((size, size), np.uint8), "background", 0.16)
    lighting = Lighting("surg", "cie_led_b3", specular=0.0, direction=(0.0, 0.0, 1.0), ambient=0.0)
    k = intrinsics(32, 48)
    pose = look_at(np.array([0.0, 0.0, 0.1]), np.zeros(3))
    frame = render(HeightMap(flat, resolution=256), textures.appearance(lighting.illuminant)[0],
                   torch.from_numpy(textures.labels), k, pose, (32, 48), lighting)
    light = load_tables().illuminants["cie_led_b3"]
    refl = reflectance_spectra(composition[:, 0, 0][None], "background")[0]
    expected = band_integrals(refl, light) / lighting.white_bands()
    # remove the optics: cos^4 vignetting of each pixel's ray
    v, u = np.mgrid[0:32, 0:48]
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(k).T
    cos4 = (rays[..., 2] / np.linalg.norm(rays, axis=-1)) ** 4
    measured = frame.signal.numpy() / (lighting.white_bands()[:, None, None] * cos4)
    centre = measured[:, 8:24, 12:36]
    assert np.all(np.abs(centre / expected[:, None, None] - 1) < 0.02)


def test_rendered_tissue_reflectance_is_physical() -> None:
    rng = np.random.default_rng(3)
    for kind in ("kidney", "liver", "colon"):
        textures = make_textures(Surface.random(kind, rng), rng, size=96)
        refl = reflectance_spectra(textures.composition.reshape(5, -1).T, textures.scattering_class)
        assert np.isfinite(refl).all() and refl.min() >= 0 and refl.max() <= 1


def _digest(root: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@pytest.mark.slow
def test_same_seed_gives_identical_files(tiny_data: dict, tmp_path: Path) -> None:
    again = generate(tmp_path / "again", "tiny", seed=0, progress=False)
    for source in ("robotic", "invivo"):
        assert _digest(Path(tiny_data[source])) == _digest(again[source])


def test_a_dataset_written_by_the_command_is_the_cache_fit_uses(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    """`python -m hykey_lit.synth --out` into fit's cache folder: fit's DataModule reuses it, no regeneration."""
    from hykey_lit.commands.synth import main
    from hykey_lit.synth.generate import GENERATOR_VERSION

    folder = tmp_path / f"synth-tiny-seed0-v{GENERATOR_VERSION}"
    main(["--out", str(folder), "--preset", "tiny"])
    assert (folder / "complete").exists()

    def regenerate(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("the dataset was generated again")

    monkeypatch.setattr("hykey_lit.synth.generate", regenerate)
    dm = HyKeyDataModule(synthetic="tiny", cache_dir=str(tmp_path))
    dm.prepare_data()
    assert dm.roots["robotic"] == folder / "robotic" and dm.scenes("robotic", "train")


def test_tiny_data_reads_with_open_scene_and_the_datamodule(tiny_data: dict) -> None:
    for source in ("robotic", "invivo"):
        for path in discover_scenes(tiny_data[source]):
            scene = open_scene(path)
            assert scene.has_depth and scene.has_poses == (source == "robotic")
            assert scene.cube(0).shape == (16, 48, 64)
    dm = HyKeyDataModule(robotic_root=str(tiny_data["robotic"]), invivo_root=str(tiny_data["invivo"]),
                         batch_size=4, frames_per_epoch=8, num_workers=0, partner_stride=2, partner_max_offset=6)
    batch = next(iter(dm.train_dataloader()))
    assert batch["source"].count("robotic") == 2 and batch["image2"].shape == (2, 16, 48, 64)
    # the field stop darkens the corners: they are masked
    from hykey_lit.models import intensity_mask

    assert not intensity_mask(batch["image0"])[:, 0, 0, 0].any()


def _neighbour_motion(poses: list[np.ndarray]) -> np.ndarray:
    """Rotation (deg) between consecutive camera-to-world poses."""
    from hykey_lit.data.formats.poses import relative_pose

    angles = []
    for a, b in zip(poses[:-1], poses[1:]):
        r, _ = relative_pose(a, b)
        angles.append(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))
    return np.asarray(angles)


@pytest.mark.parametrize("kind", ["sweep", "trocar"])
def test_a_longer_scene_moves_as_much_per_frame_as_a_short_one(kind: str) -> None:
    from hykey_lit.synth.trajectories import hemisphere_sweep, trocar_path

    target = np.array([0.0, 0.0, 0.02])

    def path(n: int, cycles: float) -> list[np.ndarray]:
        rng = np.random.default_rng(3)
        if kind == "sweep":
            return hemisphere_sweep(target, 0.12, n, rng, cycles=cycles)
        return trocar_path(target, n, rng, cycles=cycles)

    short, long = _neighbour_motion(path(40, 1.0)), _neighbour_motion(path(112, 111 / 39))
    stretched = _neighbour_motion(path(112, 1.0))  # the same path in more frames: slower per frame
    assert np.median(long) == pytest.approx(np.median(short), rel=0.25)
    assert np.median(stretched) < 0.6 * np.median(short)
    # the first 40 frames of a long sweep start where the short one does
    np.testing.assert_allclose(path(112, 111 / 39)[0], path(40, 1.0)[0], atol=1e-12)


def test_demo_preset_has_the_test_pairs_its_intervals_need() -> None:
    """>= 600 planar and >= 600 real (posed) test pairs at the demo config's partner offset: what the intervals
    of the demo's comparisons need."""
    import yaml

    from hykey_lit.configs import packaged_config
    from hykey_lit.synth.generate import PRESETS

    data = yaml.safe_load(Path(packaged_config("demo")).read_text())["data"]
    preset = PRESETS[data["synthetic"]]
    offset = data["eval_partner_offset"]
    test = [s for s in preset.robotic if s.split == "test"]
    posed = sum(max(s.frames - offset, 0) for s in test)
    planar = sum(s.frames for s in test) + sum(s.frames for s in preset.invivo if s.split == "test")
    assert data["test_frames"] is None or data["test_frames"] >= max(planar, posed)
    assert posed >= 600 and planar >= 600
    # the long test scenes keep the training scenes' motion per frame, so the offset means the same there
    train = next(s for s in preset.robotic if s.split == "train")
    assert all(abs((s.frames - 1) / s.cycles - (train.frames - 1) / train.cycles) < 1e-9 for s in test)
