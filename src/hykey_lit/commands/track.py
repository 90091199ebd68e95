"""``python -m hykey_lit.track``: keypoints tracked frame to frame through a scene.

    python -m hykey_lit.track --checkpoint runs/demo/checkpoints --scene DIR [--out FOLDER]
    python -m hykey_lit.track --detector sift --scene DIR

Each frame is detected on its own; consecutive frames are matched by the detector's own rule (mutual nearest
descriptors), and a match continues the track its first point belongs to: a track ends at the first frame where
its point has no match (``chain_tracks``). Written to the output folder: ``tracks.csv`` (one row per track and
frame), ``tracks.gif`` (the video with every live track of 3 frames or more drawn with its recent path),
``survival.png`` (the share of tracks alive n frames after they start), and ``summary.json``.

With ground truth (depth and poses, as the generated scenes have), each track's **drift**: the distance in pixels
between its point in frame f and the true reprojection into frame f of its first point (through the first frame's
depth and the relative pose), by the track's age; ``drift.png`` plots its median. A scene without depth or poses
is tracked and drawn all the same, without drift (said once).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..cli import command_entry
from ..config_checks import positive_int
from ..evaluation import make_detector
from ..evaluation.detectors import add_detector_options, add_subpixel_option, detector_option
from ..evaluation.tracking import track_scene


def main(argv: list[str] | None = None) -> dict[str, Any]:

    parser = argparse.ArgumentParser(prog="python -m hykey_lit.track", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_detector_options(parser)
    parser.add_argument("--scene", required=True, help="a scene folder")
    parser.add_argument("--out", help="output folder (default runs/track/<scene>-<detector>)")
    parser.add_argument("--frames", type=positive_int, default=None, help="track the first N frames (default all)")
    parser.add_argument("--step", type=positive_int, default=1, help="every STEP-th frame")
    parser.add_argument("--top-k", type=positive_int, default=512, help="keypoints per frame")
    parser.add_argument("--fps", type=float, default=8.0, help="frames per second of tracks.gif")
    parser.add_argument("--no-video", action="store_true", help="skip tracks.gif")
    add_subpixel_option(parser)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--no-progress", dest="progress", action="store_false")
    args = parser.parse_args(argv)
    detector = make_detector(detector_option(args.checkpoint, args.detector, "track"), args.top_k, args.device,
                             args.subpixel)
    out = Path(args.out) if args.out else Path("runs") / "track" / f"{Path(args.scene).name}-{detector.name}"
    summary = track_scene(detector, args.scene, out, args.frames, args.step, args.fps, not args.no_video,
                          args.progress)
    alive = ", ".join(f"{n}: {100 * v:.1f}%" for n, v in summary["survival"].items() if v is not None)
    print(f"{summary['tracks']} tracks over {summary['frames']} frames; alive after n frames {alive}")
    if "median_drift_px" in summary:
        drift = ", ".join(f"{n}: {v:.2f}" for n, v in summary["median_drift_px"].items() if v is not None)
        print(f"median drift (px) after n frames {drift}")
    print(f"wrote {out}")
    return summary


cli = command_entry(main)


if __name__ == "__main__":
    cli()
