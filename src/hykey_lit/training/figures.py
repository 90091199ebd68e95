"""Figures logged during training: matches of a planar pair coloured by correctness, matches of a real pair
coloured by Sampson error with a few epipolar lines, and score maps."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from ..geometry import match_mnn
from ..viz import match_figure, pseudo_rgb


def _score_image(scores: torch.Tensor) -> np.ndarray:
    import matplotlib

    cmap = matplotlib.colormaps["magma"]
    s = scores[0].float().cpu().numpy()
    return (cmap(s / max(float(s.max()), 1e-8))[..., :3] * 255).astype(np.uint8)


def training_figures(network: nn.Module, batch: dict[str, Any], top_k: int) -> dict[str, np.ndarray]:
    images = [batch["image0"][:1], batch["image1"][:1]]
    has_real = batch["index2"].numel() > 0
    if has_real:
        row = int(batch["index2"][0])
        images += [batch["image0"][row : row + 1], batch["image2"][:1]]
    outputs = network(torch.cat(images))
    found = network.extract(outputs, top_k)
    figures: dict[str, np.ndarray] = {}
    f0, f1 = found[0], found[1]
    figures["matches_planar"], _, _ = match_figure(
        pseudo_rgb(images[0][0]), pseudo_rgb(images[1][0]), f0["keypoints"].double().cpu().numpy(),
        f1["keypoints"].double().cpu().numpy(), match_mnn(f0["descriptors"], f1["descriptors"]).cpu().numpy(),
        homography=batch["H_01"][0].double().cpu().numpy(), name="planar")
    figures["scores"] = np.concatenate([_score_image(outputs["scores"][0]), _score_image(outputs["scores"][1])], 1)
    if has_real:
        g0, g2 = found[2], found[3]
        pose = tuple(batch[k][0].double().cpu().numpy() for k in ("K0", "K2", "R_02", "t_02"))
        figures["matches_real"], _, _ = match_figure(
            pseudo_rgb(images[2][0]), pseudo_rgb(images[3][0]), g0["keypoints"].double().cpu().numpy(),
            g2["keypoints"].double().cpu().numpy(), match_mnn(g0["descriptors"], g2["descriptors"]).cpu().numpy(),
            pose=pose, threshold=2.5, name="real pair")
    return figures
