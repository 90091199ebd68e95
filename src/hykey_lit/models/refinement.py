"""A learned sub-pixel refinement of detected keypoints, after "Learning to Make Keypoints Sub-Pixel Accurate"
(Kim et al., ECCV 2024): a small CNN reads a patch of the network's input and score map around each keypoint and
puts a heat map on the offsets within ``radius`` px; its soft-argmax moves the keypoint (docs/decisions.md,
"A learned keypoint refinement").

Written here: no library offers a refinement stage on the keypoints of an arbitrary detector (kornia's sub-pixel
refiners are fixed operators on dense maps). The patches are sampled at the keypoints themselves (bilinearly), so a
shift of the image moves each patch's content relative to its keypoint by what the detector missed, which is
what the refinement learns to read. Its last convolution starts at zero: an untrained refinement is the identity.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .dkd import pixels_to_grid

# the three valid 3x3 convolutions eat 3 px of the patch on each side
_RECEPTIVE_MARGIN = 3


class KeypointRefinement(nn.Module):
    """Offsets (B, K, 2) in px for keypoints (B, K, 2) from (B, C, H, W) maps (the input view and the scores).

    Args:
        in_channels: channels of the maps it reads.
        radius: the largest offset per axis in px; the heat map covers (2r + 1)^2 offsets on the pixel grid
            and the soft-argmax places the keypoint between them.
        width: channels of its hidden layers.
        seed: the seed of its initial weights, drawn from a generator of its own: building it leaves the global
            random state (and with it the detector's training) untouched.
    """

    def __init__(self, in_channels: int, radius: int = 2, width: int = 16, seed: int = 0) -> None:
        super().__init__()
        if radius < 1:
            raise ValueError(f"the refinement's radius must be >= 1 px, got {radius}")
        self.radius = radius
        with torch.random.fork_rng(devices=[]):  # the layers' own default initialisation draws from the global state
            self.layers = nn.Sequential(
                nn.Conv2d(in_channels, width, 3), nn.ReLU(),
                nn.Conv2d(width, width, 3), nn.ReLU(),
                nn.Conv2d(width, 1, 3),
            )
        side = 2 * radius + 1 + 2 * _RECEPTIVE_MARGIN
        r = torch.arange(side, dtype=torch.float32) - (side - 1) / 2
        dy, dx = torch.meshgrid(r, r, indexing="ij")
        # pixel offsets of the patch's samples from its keypoint, and of the heat map's cells
        self.register_buffer("patch_offsets", torch.stack([dx, dy], -1).reshape(-1, 2), persistent=False)
        inner = r[_RECEPTIVE_MARGIN:side - _RECEPTIVE_MARGIN]
        iy, ix = torch.meshgrid(inner, inner, indexing="ij")
        self.register_buffer("cell_offsets", torch.stack([ix, iy], -1).reshape(-1, 2), persistent=False)
        self.side = side
        self.reset_parameters(seed)

    def reset_parameters(self, seed: int = 0) -> None:
        generator = torch.Generator().manual_seed(seed)
        convs = [m for m in self.layers if isinstance(m, nn.Conv2d)]
        for conv in convs[:-1]:
            nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu", generator=generator)
            nn.init.zeros_(conv.bias)
        nn.init.zeros_(convs[-1].weight)
        nn.init.zeros_(convs[-1].bias)

    def patches(self, maps: Tensor, points: Tensor) -> Tensor:
        """(B * K, C, side, side) bilinear patches of ``maps`` centred on ``points`` (zeros outside the image)."""
        b, c, h, w = maps.shape
        k = points.shape[1]
        where = points.unsqueeze(2) + self.patch_offsets.to(points.dtype)  # (B, K, side^2, 2)
        grid = pixels_to_grid(where, h, w).view(b, k * self.side, self.side, 2).to(maps.dtype)
        sampled = F.grid_sample(maps, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
        # (B, C, K * side, side) -> (B * K, C, side, side)
        return sampled.view(b, c, k, self.side, self.side).transpose(1, 2).reshape(b * k, c, self.side, self.side)

    def forward(self, maps: Tensor, points: Tensor) -> Tensor:
        b, k = points.shape[:2]
        if k == 0:
            return points.new_zeros(b, 0, 2)
        logits = self.layers(self.patches(maps, points)).flatten(1)  # (B * K, (2r + 1)^2)
        weights = torch.softmax(logits.float(), dim=1)
        return (weights @ self.cell_offsets).view(b, k, 2).to(points.dtype)
