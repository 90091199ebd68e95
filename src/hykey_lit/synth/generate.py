"""Write synthetic datasets in the real on-disk formats (robotic with poses, in-vivo without).

Exposure times in `frame_log.csv` are the exposure gain times 15 µs: a nominal number that keeps frames and
references consistent (the radiometric calibration only uses their ratio)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..data.formats.bands import RAW_P99_COUNTS
from ..data.formats.demosaic import mosaic_from_cube
from ..data.formats.rgb import bayer_mosaic
from ..data.formats.writers import SceneWriter, save_array, write_calibration_folder, write_split
from ..progress import progress_bar
from ..spectra import xyz_to_srgb
from .render import DARK_LEVEL, Lighting, field_stop, intrinsics, render, sensor_counts
from .rgb_camera import Rig, calibrations, make_rig
from .surface import HeightMap, Surface
from .tissue import make_textures
from .trajectories import handheld_path, hemisphere_sweep, trocar_path

# v4: the release's whole scene format: RGB/ Bayer frames of a second camera (synth/rgb_camera.py), rgb_poses.csv,
# the RGB, stereo and hand-eye calibration with homographies/, a frame log with the gripper's pose; pseudo_rgb/
# is gone. The HSI frames are v3's, bit for bit (the RGB camera draws from its own random stream).
# v3: the demo's test scenes are 112 frames long (>= 600 real pairs at the demo's partner offset of 6), the blood
# content has 6 mm and 2.3 mm mottling (tissue.MOTTLE), highlights have 0.4 of their former strength
# (render.Lighting): pose is measurable on the demo cubes (docs/expected_numbers.md, "The demo benchmark").
GENERATOR_VERSION = 4
# The real camera's raw 99th percentiles per band (docs/protocol.md, Band statistics): exposure lands near them.
REAL_RAW_HI = RAW_P99_COUNTS
ILLUMINANTS = {"lap": "kinoton_75p_xenon", "surg": "cie_led_b3"}


@dataclass(frozen=True)
class SceneSpec:
    organ: str  # tag, e.g. K1
    kind: str  # kidney, liver, colon
    lighting: str  # lap, surg
    trajectory: str  # close, far, trocar, handheld
    split: str
    frames: int
    cycles: float = 1.0  # path length in units of the 40-frame path: a longer scene, same motion per frame

    def name(self, index: int) -> str:
        """``{organ}_{lighting}_{trajectory}_acquisition_{YYYY-MM-DD_HH-MM-SS}``, a distinct time per index."""
        day, rest = divmod(20 * 3600 + index * 97, 24 * 3600)
        hours, rest = divmod(rest, 3600)
        stamp = f"2024-08-{28 + day:02d}_{hours:02d}-{rest // 60:02d}-{rest % 60:02d}"
        return f"{self.organ}_{self.lighting}_{self.trajectory}_acquisition_{stamp}"


@dataclass(frozen=True)
class Preset:
    height: int
    width: int
    texture: int
    robotic: tuple[SceneSpec, ...]
    invivo: tuple[SceneSpec, ...]
    extra: dict = field(default_factory=dict)


def _organ_scenes(organs: dict[str, tuple[str, str]], combos: tuple[tuple[str, str], ...], frames: int,
                  long_test: int | None = None) -> tuple[SceneSpec, ...]:
    """One scene per organ and (lighting, trajectory); with ``long_test``, test scenes have that many frames
    along a path as much longer (the same motion between neighbouring frames as the others)."""
    def spec(tag: str, kind: str, split: str, light: str, traj: str) -> SceneSpec:
        if long_test and split == "test":
            return SceneSpec(tag, kind, light, traj, split, long_test, cycles=(long_test - 1) / (frames - 1))
        return SceneSpec(tag, kind, light, traj, split, frames)

    return tuple(spec(tag, kind, split, light, traj) for tag, (kind, split) in organs.items() for light, traj in combos)


def _patients(splits: dict[str, str], frames: int) -> tuple[SceneSpec, ...]:
    return tuple(SceneSpec(tag, "colon", "lap", "invivo", split, frames) for tag, split in splits.items())


PRESETS = {
    # seconds; for tests
    "tiny": Preset(48, 64, 256,
                   _organ_scenes({"K1": ("kidney", "train"), "K2": ("kidney", "val"), "K3": ("kidney", "test")},
                                 (("lap", "close"),), 12)
                   + (SceneSpec("L1", "liver", "surg", "trocar", "train", 12),),
                   _patients({"P1": "train", "P2": "val", "P3": "test"}, 8)),
    # the default data of `fit`: small cubes for CPU training
    "demo": Preset(80, 128, 320,
                   _organ_scenes({"K1": ("kidney", "train"), "K3": ("kidney", "train"), "L3": ("liver", "train"),
                                  "K2": ("kidney", "val"), "L2": ("liver", "val"),
                                  "K4": ("kidney", "test"), "L1": ("liver", "test")},
                                 (("lap", "close"), ("surg", "far"), ("lap", "trocar")), 40, long_test=112),
                   _patients({"P1": "train", "P2": "train", "P3": "train", "P4": "train", "P5": "val",
                              "P6": "test"}, 40)),
    # the paper's cube size and many frames; for GPU runs (hours to generate on a CPU)
    "paper": Preset(272, 512, 1024,
                    _organ_scenes({**{f"K{i}": ("kidney", "train") for i in (1, 3, 5, 6, 7)},
                                   "L3": ("liver", "train"), "K2": ("kidney", "val"), "L2": ("liver", "val"),
                                   "K4": ("kidney", "test"), "L1": ("liver", "test")},
                                  (("lap", "close"), ("lap", "far"), ("lap", "trocar"),
                                   ("surg", "close"), ("surg", "far"), ("surg", "trocar")), 300),
                    _patients({**{f"P{i}": "train" for i in range(1, 10)}, "P10": "val", "P11": "test",
                               "P12": "test"}, 400)),
}


def _poses(spec: SceneSpec, target: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    if spec.trajectory == "close":
        return hemisphere_sweep(target, rng.uniform(0.10, 0.14), spec.frames, rng, cycles=spec.cycles)
    if spec.trajectory == "far":
        return hemisphere_sweep(target, rng.uniform(0.20, 0.26), spec.frames, rng, cycles=spec.cycles)
    if spec.trajectory == "trocar":
        return trocar_path(target, spec.frames, rng, cycles=spec.cycles)
    return handheld_path(target, spec.frames, rng)


class _Organ:
    """Surface and textures of one organ, shared by all its scenes (same physical organ)."""

    def __init__(self, kind: str, seed: int, texture: int, breathing: float) -> None:
        rng = np.random.default_rng(seed)
        self.surface = Surface.random(kind, rng, breathing=breathing)
        self.height_map = HeightMap(self.surface, resolution=max(512, 2 * texture))
        self.textures = make_textures(self.surface, rng, size=texture)
        self._appearance: dict[str, torch.Tensor] = {}

    def appearance(self, illuminant: str) -> torch.Tensor:
        if illuminant not in self._appearance:
            self._appearance[illuminant] = self.textures.appearance(illuminant)[0]
        return self._appearance[illuminant]


def write_scene(root: Path, spec: SceneSpec, index: int, organ: _Organ, preset: Preset, seed: int,
                with_poses: bool, noise: bool = True, on_frame: Callable[[], None] | None = None,
                rig: Rig | None = None) -> Path:
    """Render and write one scene folder: the HSI mosaics and, through ``rig``'s RGB camera, the RGB Bayer
    frames and their poses (the release's whole scene format), with depth and tissue labels beside them."""
    rng = np.random.default_rng([seed, index, 7])
    rgb_rng = np.random.default_rng([seed, index, 11])  # its own stream: the HSI frames do not depend on it
    h, w = preset.height, preset.width
    k = intrinsics(h, w)
    rig = rig or make_rig(k, (h, w))
    lighting = Lighting(spec.lighting, ILLUMINANTS[spec.lighting])
    texture = organ.appearance(lighting.illuminant)
    labels = torch.from_numpy(organ.textures.labels)
    target = np.array([*organ.surface.centre, organ.surface.height * 0.6])
    poses = _poses(spec, target, rng)
    writer = SceneWriter(root / spec.name(index), hand_eye=rig.hand_eye)
    gain = display = None
    for i, pose in enumerate(poses):
        frame = render(organ.height_map, texture, labels, k, pose, (h, w), lighting, frame=float(i))
        if gain is None:  # exposure: per-band 99th percentiles near the real camera's (set on the first frame)
            seen = frame.seen.view(-1)
            p99 = np.percentile(frame.signal.view(16, -1)[:, seen].numpy(), 99, axis=1)
            gain = float(np.mean(REAL_RAW_HI - DARK_LEVEL) / max(np.mean(p99), 1e-9))
            y99 = np.percentile(frame.xyz[1].view(-1)[seen].numpy(), 99)
            display = 0.9 / max(float(y99), 1e-9)
        mosaic = sensor_counts(mosaic_from_cube(frame.signal), gain, rng, noise)
        exposure = int(round(gain * 15))
        rgb_pose = rig.rgb_pose(pose)
        rgb_view = render(organ.height_map, texture, labels, rig.rgb_k, rgb_pose, rig.rgb_size, lighting,
                          frame=float(i))
        writer.add_frame(i, mosaic, exposure_us=exposure, pose=pose if with_poses else None,
                         depth=frame.depth.numpy(), rgb=rgb_bayer(rgb_view.xyz, display, rgb_rng, noise),
                         rgb_pose=rgb_pose if with_poses else None)
        (writer.path / "labels").mkdir(exist_ok=True)
        save_array(writer.path / "labels" / f"{i:08d}.npy", frame.labels.numpy())
        if on_frame is not None:
            on_frame()
    # References at the frames' exposure: a 95% white tile 10 cm in front of the scope, and a capped lens.
    white_signal = 0.95 * torch.from_numpy(lighting.white_bands()).view(16, 1, 1) * field_stop(h, w)
    ray_cos = torch.from_numpy(_ray_cosines(k, h, w))
    white = sensor_counts(mosaic_from_cube(white_signal * ray_cos.pow(4)), gain, rng, noise)
    dark = sensor_counts(torch.zeros(4 * h, 4 * w), gain, rng, noise)
    return writer.finish(white=white, dark=dark, reference_exposure_us=int(round(gain * 15)))


def rgb_bayer(xyz: torch.Tensor, display: float, rng: np.random.Generator, noise: bool = True) -> np.ndarray:
    """The RGB camera's raw frame: (3, H, W) CIE XYZ -> sRGB at the exposure ``display`` -> 8 bits with
    sensor noise (1.5 counts) -> the Bayer mosaic the release stores."""
    srgb = xyz_to_srgb(xyz.permute(1, 2, 0).numpy() * display) * 255
    if noise:
        srgb = srgb + rng.normal(0.0, 1.5, srgb.shape)
    return bayer_mosaic(np.clip(np.rint(srgb), 0, 255).astype(np.uint8))


def _ray_cosines(k: np.ndarray, h: int, w: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    rays = np.stack([xx, yy, np.ones_like(xx)], -1) @ np.linalg.inv(k).T
    return rays[..., 2] / np.linalg.norm(rays, axis=-1)


def generate(out: str | Path, preset: str = "demo", seed: int = 0, progress: bool = True,
             noise: bool = True) -> dict[str, Path]:
    """Write ``out/robotic`` and ``out/invivo``, each with ``calibration/`` and ``splits/``.

    Returns:
        {"robotic": root, "invivo": root}.
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {sorted(PRESETS)}")
    p = PRESETS[preset]
    out = Path(out)
    roots = {"robotic": out / "robotic", "invivo": out / "invivo"}
    total = sum(s.frames for s in p.robotic + p.invivo)
    bar = progress_bar(total=total, desc=f"synth {preset}", unit="frame", disable=not progress)
    organs: dict[str, _Organ] = {}
    rig = make_rig(intrinsics(p.height, p.width), (p.height, p.width))
    for source, specs in (("robotic", p.robotic), ("invivo", p.invivo)):
        root = roots[source]
        root.mkdir(parents=True, exist_ok=True)
        hsi, rgb, stereo = calibrations(rig, (p.height, p.width))
        write_calibration_folder(root, hsi, rgb=rgb, stereo=stereo, rgb_to_hsi=rig.registration)
        splits: dict[str, list[str]] = {"train": [], "val": [], "test": []}
        for index, spec in enumerate(specs):
            if spec.organ not in organs:
                organ_seed = [seed, sum(map(ord, spec.organ)), len(organs)]
                organs[spec.organ] = _Organ(spec.kind, int(np.random.SeedSequence(organ_seed).generate_state(1)[0]),
                                            p.texture, breathing=0.03 if source == "invivo" else 0.0)
            offset = 0 if source == "robotic" else 200
            path = write_scene(root, spec, index + offset, organs[spec.organ], p, seed, source == "robotic",
                               noise=noise, on_frame=bar.update, rig=rig)
            splits[spec.split].append(path.name)
        for split, names in splits.items():
            write_split(root / "splits" / f"{split}.yaml", names)
        meta = {"generator_version": GENERATOR_VERSION, "preset": preset, "seed": seed, "noise": noise,
                "size": [p.height, p.width], "scenes": [asdict(s) for s in specs]}
        (root / "synth.json").write_text(json.dumps(meta, indent=1))
    bar.close()
    # the mark that the whole dataset was written: fit's cached dataset is this folder once it exists
    (out / "complete").write_text("ok\n")
    return roots
