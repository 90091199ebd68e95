"""`python -m hykey_lit.convert`: users' cubes (ENVI, band images, .npy/.mat/HDF5) as scenes; the resampling
to the camera's bands against hand-computed band integrals; open_scene's refusals of certainly-wrong cubes."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from hykey_lit.commands.convert import main as convert_main
from hykey_lit.convert.resample import ResampleError, band_matrix, to_camera_bands
from hykey_lit.data import SceneError, open_scene
from hykey_lit.data.formats.bands import WAVELENGTHS_NM
from hykey_lit.data.formats.normalisation import load_band_stats
from hykey_lit.spectra import WAVELENGTHS, load_tables

ILLUMINANT = "cie_led_b3"


def _texture(h: int, w: int, bands: int, seed: int = 0) -> np.ndarray:
    """Smooth random reflectance in [0.05, 0.6]: something SIFT finds corners in."""
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.uniform(0, 1, (h, w)), (0, 0), 1.5)
    base = (base - base.min()) / (base.max() - base.min())
    tilt = np.linspace(0.7, 1.3, bands)
    return (0.05 + 0.55 * base[..., None] ** tilt).astype(np.float32)


def test_resampling_equals_hand_computed_band_integrals() -> None:
    wl = np.arange(400.0, 721.0, 10.0)
    spectrum = 0.3 + 0.2 * np.sin(wl / 23.0)  # any spectrum: compared through its piecewise-linear reading
    t = load_tables()
    expected = np.array([sum(t.responses[b, g] * t.illuminants[ILLUMINANT][g] * np.interp(WAVELENGTHS[g], wl, spectrum)
                             for g in range(len(WAVELENGTHS))) for b in range(16)])
    got = band_matrix(wl, "reflectance", ILLUMINANT) @ spectrum
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    # a spectrum linear in wavelength is read exactly: its band integrals in closed form
    linear = 0.1 + 0.001 * (wl - 400)
    closed = (t.responses * t.illuminants[ILLUMINANT]) @ (0.1 + 0.001 * (WAVELENGTHS - 400))
    np.testing.assert_allclose(band_matrix(wl, "reflectance", ILLUMINANT) @ linear, closed, rtol=1e-12)
    # counts keep their level: a flat spectrum of 300 counts is 300 counts in every band
    np.testing.assert_allclose(band_matrix(wl, "counts") @ np.full(len(wl), 300.0), 300.0)


def test_camera_bands_pass_through_and_uncovered_or_unordered_wavelengths_are_refused() -> None:
    np.testing.assert_array_equal(band_matrix(WAVELENGTHS_NM, "counts"), np.eye(16))
    cube = np.random.default_rng(0).uniform(0, 1, (4, 5, 16))
    np.testing.assert_allclose(to_camera_bands(cube, band_matrix(WAVELENGTHS_NM + 0.5, "counts")), cube)
    with pytest.raises(ResampleError, match="covers 500-600 nm.*459 nm band"):
        band_matrix(np.arange(500.0, 601.0, 10.0))
    with pytest.raises(ResampleError, match="strictly ascending; 470 nm is followed by 460 nm"):
        band_matrix(np.array([450.0, 470.0, 460.0, 480.0]))
    np.testing.assert_allclose(band_matrix(np.arange(0.40, 0.721, 0.01)), band_matrix(np.arange(400.0, 721.0, 10.0)),
                               rtol=1e-9, atol=1e-12)  # micrometres, as ENVI headers often give them


def _convert(args: list[str]) -> int:
    return convert_main([*args, "--no-progress"])


@pytest.mark.slow
def test_envi_and_png_band_stacks_convert_to_scenes_that_evaluate(tmp_path: Path, tiny_data: dict) -> None:
    import spectral.io.envi as envi

    from hykey_lit.evaluate import main as evaluate_main
    from hykey_lit.fit import main as fit_main

    wl = np.arange(420.0, 721.0, 10.0)
    envi_dir = tmp_path / "envi"
    envi_dir.mkdir()
    for i in range(3):  # three frames of one ENVI "video", reflectance floats
        cube = _texture(48, 64, len(wl), seed=i)
        envi.save_image(str(envi_dir / f"frame{i}.hdr"), cube, metadata={"wavelength": [f"{v:g}" for v in wl]},
                        force=True)
    bands = tmp_path / "pngs"
    bands.mkdir()
    counts = (_texture(48, 64, 16, seed=7) * 4000).astype(np.uint16)  # 12-bit counts at the camera's bands
    for b, nm in enumerate(WAVELENGTHS_NM):
        cv2.imwrite(str(bands / f"band_{nm:.0f}nm.png"), counts[..., b])
    out = tmp_path / "mine"
    assert _convert([str(envi_dir), "--out", str(out), "--dry-run"]) == 0
    assert not out.exists()
    assert _convert([str(envi_dir), str(bands), "--out", str(out), "--split", "test"]) == 0
    assert _convert([str(envi_dir), "--out", str(out)]) == 2  # exists: not overwritten without --overwrite

    splits = {s: yaml.safe_load((out / "splits" / f"{s}.yaml").read_text()) for s in ("train", "val", "test")}
    assert splits == {"train": [], "val": [], "test": ["envi", "pngs"]}
    envi_scene, png_scene = open_scene(out / "envi"), open_scene(out / "pngs")
    assert len(envi_scene) == 3 and envi_scene.cube_size == (48, 64) and len(png_scene) == 1
    raw = np.load(out / "envi" / "HSI" / "00000000.npy")
    assert raw.dtype == np.uint16 and raw.shape == (48, 64, 16) and raw.min() >= 10 and raw.max() <= 1023
    # 12-bit counts at the camera's own bands map to 10 bits without resampling
    png_raw = np.load(out / "pngs" / "HSI" / "00000000.npy")
    np.testing.assert_array_equal(png_raw, np.rint(counts.astype(np.float64) * 1023 / 4095).astype(np.uint16))
    stats = load_band_stats(out / "band_stats.npz")
    assert (stats.hi > stats.lo).all() and stats.hi.max() <= 1023

    # a model trained elsewhere and SIFT, on the converted scenes, with no hand edits
    fit_main(["--config", "tiny", "--runs_dir", str(tmp_path / "runs"), "--wandb.enabled", "false", "--test", "false",
              "--data.robotic_root", str(tiny_data["robotic"]), "--data.invivo_root", str(tiny_data["invivo"])])
    ckpt = tmp_path / "runs" / "tiny" / "checkpoints" / "last.ckpt"
    result = evaluate_main(["--compare", str(ckpt), "sift", "--data", str(out), "--split", "test", "--step", "1",
                            "--top-k", "128", "--out", str(tmp_path / "eval"), "--no-figures"])
    assert set(result) == {"tiny-last", "sift"}
    for name in result:
        assert result[name]["overall"]["planar/pairs"] == 4 and "pose/maa@10" not in result[name]["overall"]
    assert result["sift"]["overall"]["planar/mma@3"] > 0.5


def test_mat_hdf5_and_npy_cubes_read_with_their_wavelengths(tmp_path: Path) -> None:
    import h5py
    from scipy.io import savemat

    wl = np.arange(450.0, 701.0, 25.0)
    cube = _texture(24, 32, len(wl), seed=3)
    savemat(tmp_path / "a.mat", {"cube": cube, "wavelengths": wl})
    with h5py.File(tmp_path / "b.h5", "w") as f:  # bands first, as many HDF5 writers store them
        f["data/cube"] = np.moveaxis(cube, -1, 0)
        f["data/wavelengths"] = wl
    np.save(tmp_path / "c.npy", cube)
    out = tmp_path / "out"
    assert _convert([str(tmp_path / "a.mat"), str(tmp_path / "b.h5"), "--out", str(out)]) == 0
    assert _convert([str(tmp_path / "c.npy"), "--out", str(out)]) == 2  # no wavelengths anywhere
    assert _convert([str(tmp_path / "c.npy"), "--out", str(out), "--wavelengths", "450:700:25"]) == 0
    a, b, c = (np.load(out / n / "HSI" / "00000000.npy") for n in "abc")
    np.testing.assert_array_equal(a, b)  # same cube, same gain (one conversion) ...
    assert a.shape == (24, 32, 16)
    # ... and the counts are dark + gain x the resampled reflectance
    signal = to_camera_bands(cube, band_matrix(wl, "reflectance", ILLUMINANT))
    gain = (a[..., 8].astype(float) - 10).mean() / signal[..., 8].mean()
    np.testing.assert_allclose(a.astype(float), np.clip(np.rint(10 + gain * signal), 0, 1023), atol=1.01)


def test_converter_refuses_what_it_cannot_convert_naming_the_file(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture) -> None:
    np.save(tmp_path / "narrow.npy", _texture(8, 8, 6))
    assert _convert([str(tmp_path / "narrow.npy"), "--out", str(tmp_path / "o"), "--wavelengths", "500:600:20"]) == 2
    assert "narrow.npy" in capsys.readouterr().err
    np.save(tmp_path / "flat.npy", _texture(8, 8, 4)[..., 0])
    assert _convert([str(tmp_path / "flat.npy"), "--out", str(tmp_path / "o"), "--wavelengths", "450,500,550,700"]) == 2
    assert "flat.npy: expected a 3-D cube" in capsys.readouterr().err
    bands = tmp_path / "bands"
    bands.mkdir()
    cv2.imwrite(str(bands / "red.png"), np.zeros((4, 4), np.uint8))
    assert _convert([str(bands), "--out", str(tmp_path / "o")]) == 2
    assert "red.png: no wavelength in the file name" in capsys.readouterr().err


def test_one_bit_depth_per_scene(tmp_path: Path) -> None:
    """A dim frame of a 12-bit video (max < 1024) is scaled as 12-bit like its bright first frame."""
    video = tmp_path / "video"
    video.mkdir()
    bright = (_texture(8, 8, 16, seed=0) * 6000).astype(np.uint16)  # up to 3600: 12-bit
    np.save(video / "a.npy", bright)
    np.save(video / "b.npy", bright // 4)  # fits 10 bits on its own
    out = tmp_path / "out"
    assert _convert([str(video), "--out", str(out), "--wavelengths", ",".join(f"{v:.2f}" for v in WAVELENGTHS_NM)]) == 0
    a, b = (np.load(out / "video" / "HSI" / f"{i:08d}.npy").astype(float) for i in (0, 1))
    np.testing.assert_allclose(b, np.rint((bright // 4).astype(np.float64) * 1023 / 4095), atol=0)
    assert abs(a.mean() / b.mean() - 4) < 0.05


def _invivo_scene(tmp_path: Path, frame: np.ndarray) -> Path:
    scene = tmp_path / "P9_acquisition_x"
    (scene / "HSI").mkdir(parents=True)
    np.save(scene / "HSI" / "00000000.npy", frame)
    return scene


def test_open_scene_refuses_constant_bands(tmp_path: Path) -> None:
    frame = np.random.default_rng(0).integers(50, 900, (20, 30, 16)).astype(np.uint16)
    frame[..., 3] = 77
    with pytest.raises(SceneError, match=r"00000000.npy: band 3 \(484 nm\) is constant \(77\)"):
        open_scene(_invivo_scene(tmp_path / "cube", frame))
    mosaic = np.random.default_rng(1).integers(50, 900, (80, 120)).astype(np.uint16)
    mosaic[3::4, 0::4] = 0  # raw index 12 = band 0 (459 nm)
    with pytest.raises(SceneError, match=r"band 0 \(459 nm\) is constant \(0\)"):
        open_scene(_invivo_scene(tmp_path / "mosaic", mosaic))


def test_open_scene_refuses_a_stated_band_order_that_is_not_the_cameras(tmp_path: Path) -> None:
    frame = np.random.default_rng(0).integers(50, 900, (20, 30, 16)).astype(np.uint16)
    scene = _invivo_scene(tmp_path, frame)
    (scene / "wavelengths_nm.txt").write_text("\n".join(f"{v:g}" for v in WAVELENGTHS_NM[::-1]))
    with pytest.raises(SceneError, match=r"wavelengths_nm.txt: wavelengths not in ascending order \(596.804 nm before"):
        open_scene(scene)
    (scene / "wavelengths_nm.txt").write_text("\n".join(f"{v:g}" for v in np.linspace(450, 700, 16)))
    with pytest.raises(SceneError, match="band 0 is at 450 nm, the camera's is 458.9 nm: resample"):
        open_scene(scene)
    (scene / "wavelengths_nm.txt").write_text("\n".join(f"{v:.2f}" for v in WAVELENGTHS_NM))
    assert len(open_scene(scene)) == 1


def test_cubes_with_poses_convert_to_the_robotic_format(tmp_path: Path) -> None:
    from hykey_lit.data import write_poses
    from hykey_lit.synth.trajectories import look_at

    frames = tmp_path / "video"
    frames.mkdir()
    for i in range(3):
        np.save(frames / f"f{i}.npy", (_texture(16, 20, 16, seed=i) * 1500).astype(np.uint16))  # 12-bit counts
    poses = {i: look_at(np.array([0.02 * i, 0.0, 0.12]), np.zeros(3)) for i in range(3)}
    write_poses(tmp_path / "poses.csv", poses)
    out = tmp_path / "robotic"
    assert _convert([str(frames), "--out", str(out), "--scene", "K9_lap_close_acquisition_x", "--split", "train",
                     "--wavelengths", ",".join(f"{v:.2f}" for v in WAVELENGTHS_NM), "--poses",
                     str(tmp_path / "poses.csv"), "--intrinsics", "14,14,9.5,7.5", "--bit-depth", "12"]) == 0
    scene = open_scene(out / "K9_lap_close_acquisition_x", kind="robotic")
    assert scene.is_mosaic and scene.cube_size == (16, 20) and len(scene) == 3
    np.testing.assert_allclose(scene.pose(1), poses[1], atol=1e-9)
    np.testing.assert_allclose(scene.K, [[14, 0, 9.5], [0, 14, 7.5], [0, 0, 1]])
    # the mosaic demosaics back to the converted counts (12 -> 10 bits, values up to ~225), to the bilinear
    # resampling of the mosaic (measured: <= 10 counts inside the border on this fine texture)
    expected = np.load(frames / "f1.npy").astype(np.float64) * 1023 / 4095
    raw = scene.raw_cube(1).numpy().transpose(1, 2, 0)
    np.testing.assert_allclose(raw[2:-2, 2:-2], expected[2:-2, 2:-2], atol=12)
    assert abs(raw.mean() - expected.mean()) < 1.0


def test_a_conversion_refused_half_way_leaves_no_scene(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The second frame of a video is corrupt: the scene's folder is not there afterwards (it is written under a
    hidden name and renamed when complete), and an earlier complete conversion of it is kept."""
    video = tmp_path / "video"
    video.mkdir()
    wavelengths = ",".join(f"{v:.2f}" for v in WAVELENGTHS_NM)
    for name in ("a", "b"):
        np.save(video / f"{name}.npy", (_texture(8, 8, 16, seed=1) * 900).astype(np.uint16))
    out = tmp_path / "out"
    assert _convert([str(video), "--out", str(out), "--wavelengths", wavelengths]) == 0
    before = (out / "video" / "HSI" / "00000001.npy").read_bytes()
    (video / "b.npy").write_bytes((video / "b.npy").read_bytes()[:60])  # truncated
    assert _convert([str(video), "--out", str(out), "--wavelengths", wavelengths, "--overwrite"]) == 2
    assert "b.npy" in capsys.readouterr().err
    assert (out / "video" / "HSI" / "00000001.npy").read_bytes() == before  # the complete scene is kept
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []  # no partial folder
    assert _convert([str(video), "--out", str(tmp_path / "fresh"), "--wavelengths", wavelengths]) == 2
    assert not (tmp_path / "fresh" / "video").exists()
    assert _convert([str(video), "--out", str(out), "--wavelengths", "400:720:0"]) == 2
    assert "--wavelengths '400:720:0': start:stop:step needs start < stop and a step > 0" in capsys.readouterr().err
    assert _convert([str(video), "--out", str(out), "--wavelengths", wavelengths, "--gain", "-5"]) == 2
    assert "--gain -5: counts per unit signal must be > 0" in capsys.readouterr().err


def _envi_frames(folder: Path, wavelength_lists: list[np.ndarray], dtype: type = np.float32) -> list[Path]:
    import spectral.io.envi as envi

    folder.mkdir()
    headers = []
    for i, wl in enumerate(wavelength_lists):
        cube = _texture(16, 16, len(wl), seed=i).astype(dtype)
        headers.append(folder / f"frame{i}.hdr")
        envi.save_image(str(headers[-1]), cube, metadata={"wavelength": [f"{v:g}" for v in wl]}, force=True)
    return headers


def _case_envi_wavelengths_differ(tmp: Path) -> tuple[list[str], str]:
    wl = np.arange(420.0, 721.0, 10.0)
    _envi_frames(tmp / "video", [wl, wl, wl + 3.0])
    return [str(tmp / "video")], "frame2.hdr: wavelengths differ from those of frame0.hdr (423 nm)"


def _case_envi_truncated(tmp: Path) -> tuple[list[str], str]:
    (header,) = _envi_frames(tmp / "video", [np.arange(420.0, 721.0, 10.0)])
    data = header.with_suffix(".img")
    data.write_bytes(data.read_bytes()[:1000])
    return [str(header)], "frame0.img: holds 1,000 bytes, but the header frame0.hdr promises 16 lines x 16 samples"


def _case_envi_wrong_data_type(tmp: Path) -> tuple[list[str], str]:
    (header,) = _envi_frames(tmp / "video", [np.arange(420.0, 721.0, 10.0)])
    text = header.read_text()
    header.write_text(text.replace("data type = 4", "data type = 5"))  # float32 data said to be float64
    return [str(header)], "frame0.img: holds 31,744 bytes, but the header frame0.hdr promises"


def _case_png_bit_depths_mixed(tmp: Path) -> tuple[list[str], str]:
    bands = tmp / "pngs"
    bands.mkdir()
    counts = (_texture(8, 8, 16) * 4000).astype(np.uint16)
    for b, nm in enumerate(WAVELENGTHS_NM):
        image = counts[..., b] if b != 5 else (counts[..., b] // 16).astype(np.uint8)
        cv2.imwrite(str(bands / f"band_{nm:.0f}nm.png"), image)
    return [str(bands)], "band_506nm.png: 8-bit image among the 16-bit bands of band_459nm.png"


def _case_float_counts(tmp: Path) -> tuple[list[str], str]:
    np.save(tmp / "counts.npy", np.rint(_texture(8, 8, 16) * 1000).astype(np.float32))
    return [str(tmp / "counts.npy"), "--wavelengths", ",".join(f"{v:.2f}" for v in WAVELENGTHS_NM)], \
        "counts.npy: floating-point values up to 600 (whole numbers, like counts)"


def _case_radiance(tmp: Path) -> tuple[list[str], str]:
    np.save(tmp / "radiance.npy", (_texture(8, 8, 16) * 37.3).astype(np.float32))
    return [str(tmp / "radiance.npy"), "--wavelengths", ",".join(f"{v:.2f}" for v in WAVELENGTHS_NM)], \
        "not reflectance's 0-1): say what they are with --values counts"


def _case_zero_band(tmp: Path) -> tuple[list[str], str]:
    cube = _texture(8, 8, 31)
    cube[..., 9] = 0.0
    np.save(tmp / "dead.npy", cube)
    return [str(tmp / "dead.npy"), "--wavelengths", "420:720:10"], "dead.npy: input band 9 (510 nm) is zero in every"


CONVERTER_CASES = {f.__name__[len("_case_"):]: f for f in (
    _case_envi_wavelengths_differ, _case_envi_truncated, _case_envi_wrong_data_type, _case_png_bit_depths_mixed,
    _case_float_counts, _case_radiance, _case_zero_band)}


@pytest.mark.parametrize("case", sorted(CONVERTER_CASES))
def test_converter_refuses_silent_mistakes_in_one_line_naming_the_file(case: str, tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture) -> None:
    argv, expected = CONVERTER_CASES[case](tmp_path)
    out = tmp_path / "out"
    assert _convert([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    assert expected in err, err
    assert not out.exists()  # refused while planning or reading: nothing written


def test_float_cubes_convert_once_their_values_are_named(tmp_path: Path) -> None:
    """What auto refuses converts when said: counts as counts, a radiance scale as reflectance (gain fitted)."""
    wl = ",".join(f"{v:.2f}" for v in WAVELENGTHS_NM)
    counts = np.rint(_texture(8, 8, 16) * 1000).astype(np.float32)
    np.save(tmp_path / "counts.npy", counts)
    assert _convert([str(tmp_path / "counts.npy"), "--wavelengths", wl, "--values", "counts", "--bit-depth", "10",
                     "--out", str(tmp_path / "a")]) == 0
    np.testing.assert_array_equal(np.load(tmp_path / "a" / "counts" / "HSI" / "00000000.npy"), counts.astype(np.uint16))
    np.save(tmp_path / "radiance.npy", _texture(8, 8, 16) * 37.3)
    assert _convert([str(tmp_path / "radiance.npy"), "--wavelengths", wl, "--values", "reflectance",
                     "--out", str(tmp_path / "b")]) == 0


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("unshare") is None, reason="needs unshare (util-linux) for a small tmpfs")
def test_a_conversion_onto_a_full_disk_leaves_no_partial_scene(tmp_path: Path) -> None:
    """On a 320 kB tmpfs (a user-namespace mount, no root needed) a 128 kB scene converts, a 384 kB one cannot: the
    command says so in one line, exit 2, and leaves the first scene whole and no partial folder."""
    disk = tmp_path / "disk"
    disk.mkdir()
    wavelengths = ",".join(f"{v:.2f}" for v in WAVELENGTHS_NM)
    for name, frames in (("small", 1), ("large", 3)):
        (tmp_path / name).mkdir()
        for i in range(frames):
            np.save(tmp_path / name / f"{i}.npy", (_texture(64, 64, 16, seed=i) * 900).astype(np.uint16))
    convert = f"{sys.executable} -m hykey_lit.convert --no-progress --wavelengths {wavelengths} --out {disk}/out"
    script = (f"mount -t tmpfs -o size=320k tmpfs {disk} && {convert} {tmp_path}/small > /dev/null && "
              f"{{ {convert} {tmp_path}/large > /dev/null; echo rc=$?; ls -A {disk}/out; "
              f"{sys.executable} -c 'import numpy, sys; print(numpy.load(sys.argv[1]).shape)' "
              f"{disk}/out/small/HSI/00000000.npy; }}")
    done = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, timeout=300)
    if done.returncode and "mount" in done.stderr:
        pytest.skip(f"no user-namespace tmpfs here: {done.stderr.strip()[:200]}")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.split()
    assert lines[0] == "rc=2"
    assert sorted(lines[1:-3]) == ["band_stats.npz", "small", "splits"]  # no "large", no hidden partial
    assert " ".join(lines[-3:]) == "(64, 64, 16)"
    (error,) = done.stderr.strip().splitlines()
    assert error.startswith("error: ") and "No space left on device" in error
