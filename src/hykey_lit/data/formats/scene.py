"""Scenes on disk: the robotic ex-vivo format (docs/protocol.md, Dataset format) and the in-vivo format
(docs/decisions.md).

``open_scene`` validates everything a user can get wrong when the scene is opened, and raises ``SceneError``
naming the file and the problem; frames are read lazily afterwards, and a frame that turns out corrupt
raises the same error.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import kornia
import numpy as np
import torch

from .bands import MOSAIC, N_BANDS
from .calibration import HSI_CALIBRATION, CameraCalibration, read_calibration, read_homography
from .checks import (
    WAVELENGTH_FILE,
    check_counts,
    check_intrinsics,
    check_poses_move,
    check_references,
    check_wavelength_file,
)
from .demosaic import demosaic
from .errors import NPY_ERRORS, SceneError
from .frame_log import read_exposures
from .normalisation import BandStats, load_band_stats
from .poses import read_poses, relative_pose
from .rgb import REGISTRATION, as_bayer, debayer, register

SceneKind = Literal["robotic", "invivo"]
FRAME_NAME = re.compile(r"^(\d{8})\.npy$")
# Frames are scanned for NaN at open when a scene's frame data is at most this large; larger scenes are
# checked frame by frame as they are read (reading 100 GB to open a dataset would help nobody).
VALUE_SCAN_LIMIT_BYTES = 1 << 30


@dataclass
class Reference:
    """A white or dark reference frame: ``white_<exposure>_<info>.npy``."""

    path: Path
    exposure: float


@dataclass
class Scene:
    """One video: frames, intrinsics, poses. Build with ``open_scene``.

    ``cube(i)`` is frame ``i`` (0-based position in ``frame_ids``) as a (16, H, W) float32 tensor in [0, 1].
    """

    path: Path
    kind: SceneKind
    frame_ids: list[int]
    frame_shape: tuple[int, ...]
    calibration: CameraCalibration | None
    band_stats: BandStats
    radiometric: bool = False
    poses: dict[int, np.ndarray] | None = None
    exposures: dict[int, float] | None = None
    white: Reference | None = None
    dark: Reference | None = None
    has_depth: bool = False
    values_checked: bool = False  # every frame's values were checked at open (else each frame is, when read)
    whole_counts: bool = False  # demosaiced cubes cast back to the mosaic's integer type (the release's loader)
    rgb_to_hsi: np.ndarray | None = None  # registration of the RGB camera's frames (``RGB/``) to the cube grid
    rgb_note: str | None = None  # why a scene with ``RGB/`` has no registered RGB, or which frames lack one
    _references: tuple[torch.Tensor, torch.Tensor] | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def K(self) -> np.ndarray | None:  # noqa: N802 - the usual name of the intrinsic matrix
        """3x3 HSI intrinsics in cube pixels (float64), or None for an in-vivo scene without calibration."""
        return None if self.calibration is None else self.calibration.camera_matrix

    @property
    def has_poses(self) -> bool:
        return self.poses is not None

    @property
    def is_mosaic(self) -> bool:
        return len(self.frame_shape) == 2

    @property
    def cube_size(self) -> tuple[int, int]:
        """(H, W) of the demosaiced cube."""
        if self.is_mosaic:
            return self.frame_shape[0] // MOSAIC, self.frame_shape[1] // MOSAIC
        return self.frame_shape[0], self.frame_shape[1]

    def __len__(self) -> int:
        return len(self.frame_ids)

    def frame_path(self, i: int) -> Path:
        return self.path / "HSI" / f"{self.frame_ids[i]:08d}.npy"

    def raw_cube(self, i: int) -> torch.Tensor:
        """Frame ``i`` demosaiced (or read as a cube), in counts (or reflectance with radiometric on)."""
        path = self.frame_path(i)
        frame = load_frame(path, self.frame_shape)
        if not self.values_checked:
            check_counts(path, frame)
        cube = self._as_cube(frame)
        if self.whole_counts and self.is_mosaic and frame.dtype.kind in "ui":
            # the release's loader: clip to the mosaic dtype's range, then truncate toward zero
            info = np.iinfo(frame.dtype)
            cube = cube.clamp_(float(info.min), float(info.max)).trunc_()
        if self.radiometric:
            cube = self._calibrate(cube, self.frame_ids[i])
        return cube

    def cube(self, i: int) -> torch.Tensor:
        """Frame ``i``: (16, H, W) float32 in [0, 1], normalised per band."""
        return self.band_stats.normalise(self.raw_cube(i))

    def pose(self, i: int) -> np.ndarray | None:
        """4x4 camera-to-world pose of frame ``i`` (metres), or None when the scene has no poses."""
        return None if self.poses is None else self.poses[self.frame_ids[i]]

    def relative_pose(self, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) mapping camera-``i`` to camera-``j`` coordinates: X_j = R X_i + t."""
        if self.poses is None:
            raise SceneError(self.path, "scene has no poses (hsi_poses.csv)")
        return relative_pose(self.pose(i), self.pose(j))

    @property
    def has_rgb(self) -> bool:
        """True when the scene has RGB camera frames (``RGB/``) and the registration to the cube's grid."""
        return self.rgb_to_hsi is not None

    def rgb(self, i: int) -> torch.Tensor:
        """(3, H, W) float32 RGB in [0, 1]: the RGB camera's frame ``i`` demosaiced and registered to the cube's
        pixel grid by ``H_rgb2hsi`` (zero where it does not reach), as the release's loader makes it."""
        if self.rgb_to_hsi is None:
            raise SceneError(self.path / "RGB", self.rgb_note or "the scene has no RGB camera frames (RGB/)")
        path = self.path / "RGB" / f"{self.frame_ids[i]:08d}.npy"
        frame = as_bayer(path, load_frame(path))
        registered = register(debayer(frame), self.rgb_to_hsi, self.cube_size)
        return torch.from_numpy(registered).permute(2, 0, 1).contiguous()

    def depth(self, i: int) -> np.ndarray:
        """(H, W) float32 z-depth in metres in the camera frame (0 where no surface), from ``depth/``."""
        if not self.has_depth:
            raise SceneError(self.path, "scene has no depth/ folder")
        path = self.path / "depth" / f"{self.frame_ids[i]:08d}.npy"
        depth = load_frame(path, self.cube_size)
        return depth.astype(np.float32)

    def _as_cube(self, frame: np.ndarray) -> torch.Tensor:
        if self.is_mosaic:
            return demosaic(frame)
        return torch.from_numpy(frame.astype(np.float32)).permute(2, 0, 1).contiguous()

    def _calibrate(self, cube: torch.Tensor, frame_id: int) -> torch.Tensor:
        """Reflectance (I - D') / (W' - D') with references scaled by the exposure ratio (docs/protocol.md, Radiometric
        calibration)."""
        assert self.white is not None and self.dark is not None and self.exposures is not None
        if self._references is None:  # demosaic the references once per scene, not per sample
            self._references = (self._as_cube(load_frame(self.white.path, self.frame_shape)),
                                 self._as_cube(load_frame(self.dark.path, self.frame_shape)))
        white, dark = self._references
        ratio = self.exposures[frame_id] / self.white.exposure
        blur = kornia.filters.GaussianBlur2d((13, 13), (2.0, 2.0), border_type="reflect")  # sigma 2, 3 sigma
        scaled = blur(torch.stack([white, dark]) * ratio)
        w_ref, d_ref = scaled[0].clamp_min(100.0), scaled[1]
        return ((cube - d_ref) / (w_ref - d_ref + 1e-6)).clamp_(0, 1)


def load_frame(path: Path, expected_shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Read one ``.npy`` frame, raising SceneError for an unreadable file, a wrong shape or NaNs."""
    _check_regular(path)
    try:
        frame = np.load(path, allow_pickle=False)
    except FileNotFoundError as exc:
        raise SceneError(path, "file not found") from exc
    except NPY_ERRORS as exc:
        raise SceneError(path, f"unreadable .npy file ({' '.join(str(exc).split())[:200]})") from exc
    if not isinstance(frame, np.ndarray):  # np.load of an .npz archive
        frame.close()
        raise SceneError(path, "an .npz archive under a .npy name: one array per .npy file is expected")
    if expected_shape is not None and tuple(frame.shape) != tuple(expected_shape):
        raise SceneError(path, f"shape {tuple(frame.shape)}, expected {tuple(expected_shape)} like the scene's "
                               "other frames")
    _check_dtype(path, frame.dtype)
    if frame.dtype.kind == "f" and not np.isfinite(frame).all():
        raise SceneError(path, f"{int((~np.isfinite(frame)).sum())} NaN or infinite values")
    return frame


def _check_dtype(path: Path, dtype: np.dtype) -> None:
    if dtype.kind not in "uif" or dtype.itemsize > 8:
        raise SceneError(path, f"dtype {dtype} is not a numeric image type (expected uint16 counts or float)")


def _check_regular(path: Path) -> None:
    """A FIFO or device under a frame's name would block the reader forever."""
    if path.exists() and not path.is_file():
        raise SceneError(path, "not a regular file (a FIFO, socket or device?)")


def _frame_header(path: Path) -> tuple[tuple[int, ...], np.dtype]:
    _check_regular(path)
    try:
        frame = np.load(path, mmap_mode="r", allow_pickle=False)
    except NPY_ERRORS as exc:
        raise SceneError(path, f"unreadable .npy file ({' '.join(str(exc).split())[:200]})") from exc
    if not isinstance(frame, np.ndarray):
        frame.close()
        raise SceneError(path, "an .npz archive under a .npy name: one array per .npy file is expected")
    return tuple(frame.shape), frame.dtype


def _check_frame_shape(path: Path, shape: tuple[int, ...], kind: SceneKind) -> None:
    if len(shape) == 2:
        if shape[0] % MOSAIC or shape[1] % MOSAIC or min(shape) < 2 * MOSAIC:
            raise SceneError(path, f"a raw mosaic must have sides that are multiples of {MOSAIC}, got {shape}")
    elif len(shape) == 3 and kind == "invivo":
        if shape[2] != N_BANDS:
            raise SceneError(path, f"a demosaiced cube must be H x W x {N_BANDS}, got {shape}")
    else:
        expected = "a 2-D raw mosaic" + (" or an H x W x 16 cube" if kind == "invivo" else "")
        raise SceneError(path, f"expected {expected}, got shape {shape}")


def _find_reference(scene: Path, prefix: str, required: bool) -> Reference | None:
    found = sorted(scene.glob(f"{prefix}_*.npy"))
    if not found:
        if required:
            raise SceneError(scene / f"{prefix}_<exposure>_<info>.npy", f"no {prefix} reference in the scene")
        return None
    if len(found) > 1:
        raise SceneError(found[1], f"more than one {prefix} reference: {[p.name for p in found]}")
    token = found[0].stem.split("_")[1] if found[0].stem.count("_") >= 1 else ""
    if not token.isdigit():
        raise SceneError(found[0], f"cannot read the exposure (µs) from the name: expected {prefix}_<int>_...")
    return Reference(found[0], float(token))


def discover_scenes(root: str | Path) -> list[Path]:
    """Scene folders under ``root``: sub-folders holding ``HSI/``, except ChArUco captures (``HE_calib_*``)
    and ``calibration/``, sorted by name."""
    root = Path(root)
    if not root.is_dir():
        raise SceneError(root, "dataset root is not a folder")
    return sorted(p for p in root.iterdir()
                  if p.is_dir() and (p / "HSI").is_dir() and not p.name.startswith("HE_") and p.name != "calibration")


@dataclass
class _Opening:
    """What the checks of ``open_scene`` learn about a scene folder, one after the other."""

    path: Path
    kind: SceneKind
    calibration_dir: Path
    radiometric: bool
    check_values: bool | None
    band_stats: BandStats | str | Path | None
    frame_ids: list[int] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    shape: tuple[int, ...] = ()
    cube_size: tuple[int, int] = (0, 0)
    white: Reference | None = None
    dark: Reference | None = None
    exposures: dict[int, float] | None = None
    poses: dict[int, np.ndarray] | None = None
    calibration: CameraCalibration | None = None
    rgb_to_hsi: np.ndarray | None = None
    rgb_note: str | None = None
    has_depth: bool = False

    @property
    def robotic(self) -> bool:
        return self.kind == "robotic"


def _frames(o: _Opening) -> None:
    """``HSI/`` holds frames named by 8-digit ids in lower-case ``.npy``; a gap in the ids is said once."""
    hsi = o.path / "HSI"
    if not hsi.is_dir():
        raise SceneError(hsi, "no HSI/ folder of frames")
    files = sorted(hsi.glob("*.npy"))
    other_case = sorted(f.name for f in hsi.iterdir() if f.suffix.lower() == ".npy" and f.suffix != ".npy")
    if other_case:
        raise SceneError(hsi / other_case[0], "frame files end in lower-case .npy (this one would be left out)")
    strays = [f.name for f in files if not FRAME_NAME.match(f.name)]
    if strays:
        raise SceneError(hsi / strays[0], "frame files must be named by an 8-digit frame id (00000042.npy)")
    if not files:
        raise SceneError(hsi, "no frames (HSI/########.npy)")
    o.files, o.frame_ids = files, [int(f.stem) for f in files]
    gaps = [(a, b) for a, b in zip(o.frame_ids, o.frame_ids[1:]) if b != a + 1]
    if gaps:  # fine if intended (a subsampled video); partners are taken by position, so say so once
        first, missing = gaps[0][0], sum(b - a - 1 for a, b in gaps)
        warnings.warn(f"{hsi}: {missing} frame ids are missing between {o.frame_ids[0]} and {o.frame_ids[-1]} "
                      f"(first gap after {first:08d}.npy): real partners are taken by position in the frame list",
                      stacklevel=4)


def _wavelengths(o: _Opening) -> None:
    """A ``wavelengths_nm.txt`` beside ``HSI/`` states the camera's 16 ascending bands."""
    if (o.path / WAVELENGTH_FILE).exists():
        check_wavelength_file(o.path / WAVELENGTH_FILE)


def _frame_headers(o: _Opening) -> None:
    """Every frame has the first one's shape (a mosaic with sides multiples of 4, or an H x W x 16 cube) and a
    dtype the camera writes; the values are scanned now when they total at most 1 GiB."""
    o.shape, dtype = _frame_header(o.files[0])
    _check_frame_shape(o.files[0], o.shape, o.kind)
    o.cube_size = (o.shape[0] // MOSAIC, o.shape[1] // MOSAIC) if len(o.shape) == 2 else (o.shape[0], o.shape[1])
    total = 0
    for f in o.files:
        f_shape, f_dtype = _frame_header(f)
        if f_shape != o.shape:
            raise SceneError(f, f"shape {f_shape}, expected {o.shape} like {o.files[0].name}")
        _check_dtype(f, f_dtype)
        total += int(np.prod(f_shape)) * f_dtype.itemsize
    if o.check_values is None:
        o.check_values = total <= VALUE_SCAN_LIMIT_BYTES


def _frame_values(o: _Opening) -> None:
    """No NaN, negative, all-zero, saturated or out-of-range frames (``checks.check_counts``)."""
    if o.check_values:
        for f in o.files:
            check_counts(f, load_frame(f, o.shape))


def _references(o: _Opening) -> None:
    """White and dark references (required for robotic scenes and reflectance) at one exposure, shaped as the
    frames, the white above the dark."""
    o.white = _find_reference(o.path, "white", required=o.robotic or o.radiometric)
    o.dark = _find_reference(o.path, "dark", required=o.robotic or o.radiometric or o.white is not None)
    white, dark = o.white, o.dark
    if white is not None and dark is None:
        raise SceneError(o.path / "dark_<exposure>_<info>.npy", "white reference present but no dark reference")
    if white is None or dark is None:
        return
    if white.exposure != dark.exposure:
        raise SceneError(dark.path, f"dark exposure {dark.exposure:g} µs differs from white {white.exposure:g} µs")
    for ref in (white, dark):
        ref_shape, ref_dtype = _frame_header(ref.path)
        if ref_shape != o.shape:
            raise SceneError(ref.path, f"shape {ref_shape}, expected {o.shape} like the frames")
        _check_dtype(ref.path, ref_dtype)
    if white.exposure <= 0:
        raise SceneError(white.path, f"exposure {white.exposure:g} µs in the name: must be > 0")
    white_frame, dark_frame = load_frame(white.path, o.shape), load_frame(dark.path, o.shape)
    check_counts(white.path, white_frame, reference=True)
    check_references(white.path, white_frame, dark_frame)


def _frame_log(o: _Opening) -> None:
    """``frame_log.csv`` (required for robotic scenes and reflectance): positive exposures, one per frame for
    reflectance."""
    log = o.path / "frame_log.csv"
    if log.exists():
        o.exposures = read_exposures(log)
    elif o.robotic or o.radiometric:
        raise SceneError(log, "missing (needed for exposures)")
    if o.exposures is not None:
        bad = [fid for fid, e in o.exposures.items() if not e > 0]
        if bad:
            raise SceneError(log, f"camera_exposure_hsi of frame {bad[0]} is {o.exposures[bad[0]]:g} µs: must be > 0")
    if o.radiometric:
        missing = [fid for fid in o.frame_ids if fid not in (o.exposures or {})]
        if missing:
            raise SceneError(log, f"no exposure for frame {missing[0]}")


def _poses(o: _Opening) -> None:
    """A robotic scene has a pose for every frame (unit quaternions), and the camera moves."""
    if not o.robotic:
        return
    pose_file = o.path / "hsi_poses.csv"
    if not pose_file.exists():
        raise SceneError(pose_file, "missing: a robotic scene needs camera poses")
    o.poses = read_poses(pose_file)
    missing = [fid for fid in o.frame_ids if fid not in o.poses]
    if missing:
        raise SceneError(pose_file, f"no pose for frame {missing[0]}")
    check_poses_move(pose_file, {fid: o.poses[fid] for fid in o.frame_ids})


def _calibration(o: _Opening) -> None:
    """``<calibration>/HSI/calibration_data.xml`` (required for robotic scenes): intrinsics that fit the cube."""
    calib_file = o.calibration_dir / HSI_CALIBRATION
    if calib_file.exists() or o.robotic:
        o.calibration = read_calibration(calib_file)
        check_intrinsics(calib_file, o.calibration.camera_matrix, o.cube_size)


def _rgb_camera(o: _Opening) -> None:
    """``RGB/`` frames and the registration to the cube (``_rgb_registration``)."""
    o.rgb_to_hsi, o.rgb_note = _rgb_registration(o.path, o.calibration_dir, o.frame_ids)


def _depth(o: _Opening) -> None:
    """A ``depth/`` folder (generated scenes) has a finite map of the cube's size for every frame."""
    o.has_depth = (o.path / "depth").is_dir()
    if not o.has_depth:
        return
    for fid in o.frame_ids:
        depth_file = o.path / "depth" / f"{fid:08d}.npy"
        if not depth_file.exists():
            raise SceneError(depth_file, "missing depth map for this frame")
        depth_shape, _ = _frame_header(depth_file)
        if depth_shape != o.cube_size:
            raise SceneError(depth_file, f"depth map of shape {depth_shape}, the cube is {o.cube_size}")
        if o.check_values:
            load_frame(depth_file, o.cube_size)  # NaN or infinite depths are refused


def _band_stats(o: _Opening) -> None:
    """The band stats (given, a file, or the camera's) hold the camera's 16 bands."""
    if o.band_stats is None or isinstance(o.band_stats, (str, Path)):
        o.band_stats = load_band_stats(o.band_stats, o.radiometric)
    if len(o.band_stats.lo) != N_BANDS:
        raise SceneError(o.path, f"band stats hold {len(o.band_stats.lo)} bands, the camera has {N_BANDS}")


# ``open_scene``'s checks in the order they run: each names the file and the problem (``SceneError``) or records
# what it read; a new check is a function here and a line in this list.
SCENE_CHECKS = (("frames", _frames), ("wavelengths", _wavelengths), ("frame headers", _frame_headers),
                ("frame values", _frame_values), ("references", _references), ("frame log", _frame_log),
                ("poses", _poses), ("calibration", _calibration), ("rgb camera", _rgb_camera), ("depth", _depth),
                ("band stats", _band_stats))


def open_scene(
    path: str | Path,
    *,
    calibration_dir: str | Path | None = None,
    band_stats: BandStats | str | Path | None = None,
    radiometric: bool = False,
    kind: SceneKind | None = None,
    check_values: bool | None = None,
    whole_counts: bool = False,
) -> Scene:
    """Open and validate a scene folder (the checks of ``SCENE_CHECKS``, in order).

    Args:
        path: the scene folder (``HSI/########.npy`` frames, ...).
        calibration_dir: folder with ``HSI/calibration_data.xml``; default ``<dataset root>/calibration``.
        band_stats: stats or a stats file; default the real camera's raw-count stats.
        radiometric: white/dark calibration to reflectance (needs references and ``frame_log.csv``).
        kind: ``"robotic"`` (poses required) or ``"invivo"``; default robotic iff ``hsi_poses.csv`` exists.
        check_values: scan every frame for NaNs now; default when the frames total at most 1 GiB (otherwise
            each frame is checked when read).
        whole_counts: cast each demosaiced cube back to the raw mosaic's integer counts, as the release's
            loader does (``evaluate --protocol reference``); default float cubes (docs/decisions.md).

    Raises:
        SceneError: naming the file and the problem.
    """
    path = Path(path)
    if not path.is_dir():
        raise SceneError(path, "scene folder not found")
    kind = kind or ("robotic" if (path / "hsi_poses.csv").exists() else "invivo")
    o = _Opening(path, kind, Path(calibration_dir) if calibration_dir is not None else path.parent / "calibration",
                 radiometric, check_values, band_stats)
    for _name, check in SCENE_CHECKS:
        check(o)
    assert isinstance(o.band_stats, BandStats)
    return Scene(path=path, kind=kind, frame_ids=o.frame_ids, frame_shape=o.shape, calibration=o.calibration,
                 band_stats=o.band_stats, radiometric=radiometric, poses=o.poses, exposures=o.exposures,
                 white=o.white, dark=o.dark, has_depth=o.has_depth, values_checked=bool(o.check_values),
                 whole_counts=whole_counts, rgb_to_hsi=o.rgb_to_hsi, rgb_note=o.rgb_note)


def _rgb_registration(path: Path, calib_dir: Path, frame_ids: list[int]) -> tuple[np.ndarray | None, str | None]:
    """(H_rgb2hsi, note) of a scene with ``RGB/`` frames; (None, None) without them. The release's loader
    skips a scene without ``RGB/`` and every frame without its RGB frame; here both stay HSI data, and the
    note says what the RGB side lacks."""
    folder = path / "RGB"
    if not folder.is_dir():
        return None, None
    registration = calib_dir / REGISTRATION
    if not registration.is_file():
        return None, f"no {registration}: the RGB frames cannot be registered to the cube"
    names = {f.name for f in folder.glob("*.npy")}
    missing = [fid for fid in frame_ids if f"{fid:08d}.npy" not in names]
    if names:
        first = folder / sorted(names)[0]
        shape, dtype = _frame_header(first)
        if len(shape) != 2 or dtype.kind not in "ui":
            raise SceneError(first, f"an RGB frame must be a 2-D raw 8-bit Bayer array, got {shape} {dtype}")
    note = (f"{len(missing)} of {len(frame_ids)} HSI frames have no RGB frame (first: RGB/{missing[0]:08d}.npy; "
            "the release's loader leaves such frames out)") if missing else None
    return read_homography(registration), note
