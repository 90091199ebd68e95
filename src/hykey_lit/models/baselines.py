"""The paper's learned HSI baselines, with HyKeyNet's detection interface (trainable by ``fit``).

- ``HSAlikeNet`` (``hs_alike``): an ALIKE-style 2D CNN on the 16 bands as channels: four stages (the first at
  full resolution, then 2x, 4x and 4x pooling), each map upsampled and concatenated, a 3x3 head to D + 1.
- ``HSSPNNet`` (``hsspn``): a SuperPoint-style 2D CNN on the stacked bands (Ma et al. 2022): a VGG encoder to
  1/8 resolution, a 65-channel cell head (64 positions + dustbin) turned into a full-resolution score map
  by depth-to-space, and a coarse descriptor head upsampled bilinearly.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .base import DenseKeypointNet
from .masking import MASK_MAX_MEAN, MASK_MIN_MEAN
from .registry import register_network


def _conv(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class _DetectorDefaults(DenseKeypointNet):
    def _common(self, bands: int, channels: tuple[int, ...], dim: int, radius: int, temperature: float,
                top_k: int) -> tuple[int, ...]:
        """Store the detection settings and the constructor arguments (for checkpoints); returns channels."""
        if bands < 1:
            raise ValueError(f"bands must be >= 1, got {bands}")
        if len(channels) != 4 or min(channels) < 1:
            raise ValueError(f"{type(self).__name__} needs four positive stage widths, got {channels}")
        self.bands, self.dim, self.radius, self.temperature, self.top_k = bands, dim, radius, temperature, top_k
        self.mask_min, self.mask_max = MASK_MIN_MEAN, MASK_MAX_MEAN
        self.init_args = {"bands": bands, "channels": list(channels), "dim": dim, "radius": radius,
                          "temperature": temperature, "top_k": top_k}
        return tuple(channels)


@register_network("hs_alike", "hykey_lit.models.HSAlikeNet")
class HSAlikeNet(_DetectorDefaults):
    """ALIKE-style network on bands as channels (``hs_alike``)."""

    pad_multiple = 32

    def __init__(self, bands: int = 16, channels: tuple[int, int, int, int] = (32, 64, 128, 128), dim: int = 128,
                 radius: int = 2, temperature: float = 0.1, top_k: int = 1024) -> None:
        super().__init__()
        c1, c2, c3, c4 = self._common(bands, channels, dim, radius, temperature, top_k)
        self.block1 = nn.Sequential(_conv(bands, c1), _conv(c1, c1))
        self.block2 = nn.Sequential(_conv(c1, c2), _conv(c2, c2))
        self.block3 = nn.Sequential(_conv(c2, c3), _conv(c3, c3))
        self.block4 = nn.Sequential(_conv(c3, c4), _conv(c4, c4))
        self.head = nn.Sequential(_conv(c1 + c2 + c3 + c4, dim), nn.Conv2d(dim, dim + 1, 3, padding=1))

    def dense(self, x: Tensor) -> tuple[Tensor, Tensor]:
        f1 = self.block1(x)
        f2 = self.block2(F.max_pool2d(f1, 2))
        f3 = self.block3(F.max_pool2d(f2, 4))
        f4 = self.block4(F.max_pool2d(f3, 4))
        size = x.shape[-2:]
        up = [f1] + [F.interpolate(f, size=size, mode="bilinear", align_corners=True) for f in (f2, f3, f4)]
        out = self.head(torch.cat(up, dim=1))
        return out[:, -1:], out[:, :-1]


@register_network("hsspn", "hykey_lit.models.HSSPNNet")
class HSSPNNet(_DetectorDefaults):
    """SuperPoint-style network on stacked bands (``hsspn``)."""

    pad_multiple = 8

    def __init__(self, bands: int = 16, channels: tuple[int, int, int, int] = (64, 64, 128, 128), dim: int = 128,
                 radius: int = 2, temperature: float = 0.1, top_k: int = 1024) -> None:
        super().__init__()
        c1, c2, c3, c4 = self._common(bands, channels, dim, radius, temperature, top_k)
        self.encoder = nn.Sequential(
            _conv(bands, c1), _conv(c1, c1), nn.MaxPool2d(2), _conv(c1, c2), _conv(c2, c2), nn.MaxPool2d(2),
            _conv(c2, c3), _conv(c3, c3), nn.MaxPool2d(2), _conv(c3, c4), _conv(c4, c4))
        self.detector = nn.Sequential(_conv(c4, 256), nn.Conv2d(256, 65, 1))
        self.descriptor = nn.Sequential(_conv(c4, 256), nn.Conv2d(256, dim, 1))

    def dense(self, x: Tensor) -> tuple[Tensor, Tensor]:
        features = self.encoder(x)
        cells = F.softmax(self.detector(features), dim=1)[:, :64]  # drop the dustbin
        prob = F.pixel_shuffle(cells, 8).clamp(1e-6, 1 - 1e-6)
        logits = torch.log(prob) - torch.log1p(-prob)  # the base class applies the sigmoid
        descriptors = F.interpolate(self.descriptor(features), size=x.shape[-2:], mode="bilinear",
                                    align_corners=True)
        return logits, descriptors

