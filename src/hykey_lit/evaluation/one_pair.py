"""One pair in, a match figure out, the numbers returned: the library of ``python -m hykey_lit.infer``.

``pair="planar"`` matches a frame with its synthetic homography warp (the evaluation's deterministic ``paper``
warp); ``pair="real"`` with the frame ``step`` later (earlier at the end of the scene), coloured by the Sampson
distance to the ground-truth epipolar geometry."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..config_checks import ConfigError
from ..data import PairDataset, open_scene
from ..features import Features
from ..metrics import PlanarMetrics, PoseMetrics
from ..metrics.scoring import PairScores
from ..viz import match_figure, pseudo_rgb
from .detectors import EvaluatedDetector


def infer_pair(detector: EvaluatedDetector, scene_dir: str | Path, index: int, pair: str = "planar", step: int = 25,
               threshold: float = 3.0, out: str | Path = "matches.png", band_stats: str | None = None
               ) -> dict[str, float]:
    """Detect, match and draw one pair; returns the numbers of the title. The cube is normalised with
    ``band_stats`` (a file), else with the stats the detector was trained on, else the camera's."""
    stats = band_stats if band_stats is not None else detector.band_stats
    scene = open_scene(scene_dir, check_values=False, band_stats=stats)
    if not 0 <= index < len(scene):
        raise ConfigError(f"--index {index}: the scene {scene.name} has frames 0 to {len(scene) - 1}")
    real = pair == "real"
    dataset = PairDataset([scene], source=scene.kind, with_partner=real, warp="paper", augment_strength=0.0,
                          partner_offset=step, seed=43, stack_rgb=detector.stack_rgb)
    sample = dataset[(index, 0)]
    other = sample["image2"] if real else sample["image1"]
    p0, p1 = detector.detect([sample["image0"], other])
    m = detector.match(p0, p1)
    name = detector.name
    geometry = {"pose": tuple(sample[k].double().numpy() for k in ("K0", "K2", "R_02", "t_02"))} if real else \
        {"homography": sample["H_01"].double().numpy()}
    detail = f"(real motion, frames {sample['frame0']}-{sample['frame2']})" if real else ""
    _, title, numbers = match_figure(pseudo_rgb(sample["image0"]), pseudo_rgb(other), p0["keypoints"],
                                     p1["keypoints"], m, threshold=threshold, name=name, detail=detail, path=str(out),
                                     show_keypoints=True, **geometry)
    numbers.update(_pair_row(p0, p1, m, sample, real))
    print(title)
    print(", ".join(f"{k} {v:.3f}" for k, v in numbers.items() if k not in ("mma", "median_sampson_px")))
    print(f"saved {out}")
    return {"keypoints0": len(p0["keypoints"]), "keypoints1": len(p1["keypoints"]), "matches": len(m), **numbers}


def _pair_row(p0: Features, p1: Features, matches: np.ndarray, sample: dict[str, Any],
              real: bool) -> dict[str, float]:
    """The pair's row from the scoring core that validation, test and ``evaluate`` use (``metrics/scoring.py``):
    Rep / MS / MMA / MHA at every threshold for a planar pair, the pose error for a real one."""
    scores = PairScores()
    if real:
        scores.pose(p0["keypoints"], p1["keypoints"], matches, sample["K0"].double().numpy(),
                    sample["K2"].double().numpy(), sample["R_02"].double().numpy(), sample["t_02"].double().numpy(),
                    [PoseMetrics()])
    else:
        scores.planar(torch.from_numpy(p0["keypoints"]), torch.from_numpy(p1["keypoints"]), sample["H_01"],
                      tuple(sample["image0"].shape[-2:]), [PlanarMetrics()], matches=torch.from_numpy(matches))
    planar_rows, pose_rows = scores.resolve()
    row = (pose_rows or planar_rows)[0]
    return {k: float(v) for k, v in row.items() if k != "matches"}


def check_image_path(out: str | Path) -> None:
    """A figure path matplotlib can write, in a folder that exists or can be made (before any work)."""
    from matplotlib.figure import Figure

    kinds = Figure().canvas.get_supported_filetypes()
    suffix = Path(out).suffix.lower().lstrip(".")
    if suffix not in kinds:
        raise ConfigError(f"--out {out}: not an image type matplotlib writes (one of {', '.join(sorted(kinds))})")
