"""A plain per-image DKD, written the straightforward way (unfold the whole map, loop over images), as the
baseline the batched detector of ``hykey_lit.models.dkd`` is measured against. Not used by the package."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from hykey_lit.models.dkd import simple_nms


def per_image_dkd(scores: torch.Tensor, top_k: int, radius: int = 2, temperature: float = 0.1
                  ) -> list[dict[str, torch.Tensor]]:
    b, _, h, w = scores.shape
    side = 2 * radius + 1
    r = torch.arange(-radius, radius + 1, dtype=scores.dtype)
    dy, dx = torch.meshgrid(r, r, indexing="ij")
    grid = torch.stack([dx.reshape(-1), dy.reshape(-1)], dim=-1)
    out = []
    for i in range(b):
        s = scores[i : i + 1]
        peaks = simple_nms(s.detach(), radius)
        peaks[..., : radius + 1, :] = 0
        peaks[..., :, : radius + 1] = 0
        peaks[..., h - radius :, :] = 0
        peaks[..., :, w - radius :] = 0
        idx = peaks.flatten().topk(min(top_k, h * w)).indices
        patches = F.unfold(s, side, padding=radius)[0].t()[idx]  # the whole map unfolded, then indexed
        e = torch.exp((patches - patches.max(dim=1, keepdim=True).values.detach()) / temperature)
        e = e / e.sum(dim=1, keepdim=True)
        residual = e @ grid
        disp = (e * ((grid[None] - residual[:, None]) / radius).pow(2).sum(-1)).sum(-1)
        kp = torch.stack([idx % w, idx // w], dim=-1).to(s.dtype) + residual
        norm = kp / torch.tensor([w - 1, h - 1], dtype=s.dtype) * 2 - 1
        kscore = F.grid_sample(s, norm.view(1, 1, -1, 2), align_corners=True)[0, 0, 0]
        out.append({"keypoints": kp, "scores": kscore, "dispersity": disp})
    return out
