"""``python -m hykey_lit.convert``: your own spectral cubes as hykey_lit scenes.

    python -m hykey_lit.convert CUBES... --out ROOT [--split test] [--dry-run]

Each input becomes one scene of the in-vivo format (``ROOT/<name>/HSI/########.npy``, H x W x 16 uint16 counts in
ascending wavelength order), or of the robotic format with ``--poses`` and ``--intrinsics``. An input is an ENVI
header (``.hdr``, wavelengths from the header), a ``.npy`` / ``.mat`` / HDF5 array (wavelengths from a
``wavelengths`` entry or ``--wavelengths``), a folder of per-band PNG/TIFF images (wavelengths from the file names,
e.g. ``band_532nm.png``, or ``--wavelengths``), or a folder of such cube files (one frame each).

Any spectral sampling is resampled to the camera's 16 bands through its measured responses (``convert/resample.py``);
reflectance is seen under ``--illuminant`` and scaled so that the bands' 99th percentiles land where the real
camera's do (``--gain`` fixes the scale); counts of any bit depth are mapped to 10 bits. ``ROOT/band_stats.npz``
(the scenes' 1st/99th percentiles) and ``ROOT/splits/*.yaml`` are written too. Then, e.g.:

    python -m hykey_lit.evaluate --data ROOT --split test --compare runs/demo/checkpoints sift
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..cli import command_entry
from ..config_checks import ConfigError
from ..convert.scenes import auto_gain, describe, plan_scenes, write_scenes, write_splits_and_stats
from ..data.formats.errors import SceneError


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.convert", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("inputs", nargs="+", help="cubes: .hdr, .npy, .mat, .h5, a band-image folder, or a folder "
                                                  "of cube files (one scene per input)")
    parser.add_argument("--out", required=True, help="dataset root to write (scenes, splits/, band_stats.npz)")
    parser.add_argument("--scene", help="scene folder name (one input only; default: the input's name)")
    parser.add_argument("--split", default="test", choices=("train", "val", "test"))
    parser.add_argument("--wavelengths", help="nm of the input's bands: 450,460,... or 450:700:10 or a file")
    parser.add_argument("--key", help="the cube's array name in a .mat / HDF5 file")
    parser.add_argument("--values", default="auto", choices=("auto", "reflectance", "counts"),
                        help="auto: integers are counts, floats reflectance")
    parser.add_argument("--bit-depth", type=int, help="counts: the sensor's bits (default: the smallest that fits)")
    parser.add_argument("--gain", type=float, help="reflectance: counts per unit band signal (default: automatic)")
    parser.add_argument("--illuminant", default="cie_led_b3", help="light for reflectance (resources/spectra)")
    parser.add_argument("--poses", help="hsi_poses.csv for the frames in order: write the robotic format")
    parser.add_argument("--intrinsics", help="with --poses: fx,fy,cx,cy in the cube's pixels")
    parser.add_argument("--overwrite", action="store_true", help="replace existing scene folders")
    parser.add_argument("--dry-run", action="store_true", help="print what would be written, write nothing")
    parser.add_argument("--no-progress", dest="progress", action="store_false")
    args = parser.parse_args(argv)
    if args.poses and not args.intrinsics:
        parser.error("--poses needs --intrinsics fx,fy,cx,cy (the robotic format has a calibration)")
    try:
        plans = plan_scenes(args)
        if args.gain is not None and not args.gain > 0:
            raise ConfigError(f"--gain {args.gain:g}: counts per unit signal must be > 0")
        gain = args.gain if args.gain is not None else auto_gain(plans, args)
        print(describe(plans, gain, args))
        if args.dry_run:
            print("dry run: nothing written")
            return 0
        out = Path(args.out)
        written = write_scenes(plans, gain, args)
        stats = write_splits_and_stats(out, [p.name for p in written], args.split, args.progress)
    except (SceneError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(written)} scene(s) under {out}; band stats {stats}")
    print(f"evaluate: python -m hykey_lit.evaluate --data {out} --split {args.split} --detector sift")
    return 0


cli = command_entry(main)


if __name__ == "__main__":
    cli()
