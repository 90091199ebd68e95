"""Figures logged during training: matches of a planar pair coloured by correctness, matches of a real pair
coloured by Sampson error with a few epipolar lines, and score maps."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from ..geometry import fundamental_from_pose, match_mnn, sampson_distance, warp_points
from ..viz import correctness_colours, error_colours, plot_matches, pseudo_rgb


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
    m = match_mnn(f0["descriptors"], f1["descriptors"])
    p0, p1 = f0["keypoints"][m[:, 0]].double().cpu(), f1["keypoints"][m[:, 1]].double().cpu()
    err = (warp_points(p0[None], batch["H_01"][:1].double().cpu())[0] - p1).norm(dim=1).numpy()
    figures["matches_planar"] = plot_matches(
        pseudo_rgb(images[0][0]), pseudo_rgb(images[1][0]), p0.numpy(), p1.numpy(), correctness_colours(err, 3.0),
        title=f"planar: {len(m)} matches, MMA@3 {100 * float((err <= 3).mean()) if len(m) else 0:.1f}%")
    figures["scores"] = np.concatenate([_score_image(outputs["scores"][0]), _score_image(outputs["scores"][1])], 1)
    if has_real:
        g0, g2 = found[2], found[3]
        m = match_mnn(g0["descriptors"], g2["descriptors"])
        q0, q2 = g0["keypoints"][m[:, 0]].double().cpu(), g2["keypoints"][m[:, 1]].double().cpu()
        f = fundamental_from_pose(batch["K0"][0].double().cpu(), batch["K2"][0].double().cpu(),
                                  batch["R_02"][0].double().cpu(), batch["t_02"][0].double().cpu())
        sampson = sampson_distance(q0[None], q2[None], f[None])[0].numpy() if len(m) else \
            np.zeros(0)
        lines = (torch.cat([q0[:5], torch.ones(min(5, len(q0)), 1, dtype=q0.dtype)], 1) @ f.T).numpy()
        figures["matches_real"] = plot_matches(
            pseudo_rgb(images[2][0]), pseudo_rgb(images[3][0]), q0.numpy(), q2.numpy(), error_colours(sampson, 5.0),
            title=f"real pair: {len(m)} matches, median Sampson {np.median(sampson) if len(m) else 0:.2f} px",
            lines1=lines)
    return figures
