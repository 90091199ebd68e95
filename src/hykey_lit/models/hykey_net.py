"""HyKeyNet: the HyKey 3D-2D network, layer for layer as SPEC Part B 3."""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .base import DenseKeypointNet
from .cpu_conv import conv3x3
from .descriptor_field import HeadDescriptorField
from .masking import MASK_MAX_MEAN, MASK_MIN_MEAN, intensity_mask
from .spectral_conv import as_nchw, as_nhwc, fold_batch_norm, spectral_conv_bn_relu
from .upsampled_conv import conv3x3_of_upsampled

Implementation = Literal["fast", "plain"]


class ConvUnit3d(nn.Module):
    """Conv3d (3x3x3, stride (2, 1, 1), padding 1) + BatchNorm3d + ReLU."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv = nn.Conv3d(in_channels, out_channels, kernel_size=3, stride=(2, 1, 1), padding=1)
        self.bn = nn.BatchNorm3d(out_channels)

    def forward(self, x: Tensor) -> Tensor:
        """Standard layout (B, C, D, H, W): the plain implementation."""
        return F.relu(self.bn(self.conv(x)))

    def forward_band_major(self, x: Tensor) -> Tensor:
        """Band-major layout (B, D, H, W, C): same numbers through 2D kernels (see ``spectral_conv``)."""
        return spectral_conv_bn_relu(x, self.conv, self.bn)


class EncoderStage(nn.Module):
    """``units`` ConvUnit3d followed by a (1, 2, 2) spatial max-pool."""

    def __init__(self, in_channels: int, out_channels: int, units: int) -> None:
        super().__init__()
        self.units = nn.ModuleList(
            ConvUnit3d(in_channels if i == 0 else out_channels, out_channels) for i in range(units)
        )

    def forward(self, x: Tensor) -> Tensor:
        for unit in self.units:
            x = unit(x)
        return F.max_pool3d(x, kernel_size=(1, 2, 2), stride=(1, 2, 2))

    def forward_band_major(self, x: Tensor) -> Tensor:
        for unit in self.units:
            x = unit.forward_band_major(x)
        b = x.shape[0]
        pooled = as_nhwc(F.max_pool2d(as_nchw(x.flatten(0, 1)), kernel_size=2, stride=2))
        return pooled.view(b, -1, *pooled.shape[1:])


class HyKeyNet(DenseKeypointNet):
    """HyKey keypoint detector and descriptor for hyperspectral cubes.

    Args:
        bands: spectral bands of the input cube (any >= 1; the encoder halves the band depth per conv unit).
        channels: encoder stage widths c1, c2, c3 (paper 32, 64, 128).
        dim: descriptor dimension D (paper 128).
        units_per_stage: conv units per encoder stage (paper 2).
        radius: DKD radius (paper 2).
        temperature: DKD soft-argmax temperature (paper 0.1).
        top_k: default keypoints per image for ``detect``.
        mask_min, mask_max: bounds of the intensity validity mask (SPEC Part B 1.9).
        implementation: ``"fast"`` (Conv3d as batched 2D convs without the taps that only see padding, folded
            eval batch norms, the two coarser head inputs convolved before upsampling, a faster CPU conv backward,
            descriptors only where sampled on request; see ``spectral_conv``, ``upsampled_conv``, ``cpu_conv``
            and ``descriptor_field``) or ``"plain"`` (the layers as written, nn.Conv3d and all). Same
            parameters and outputs (up to float rounding).
    """

    pad_multiple = 32

    def __init__(
        self,
        bands: int = 16,
        channels: tuple[int, int, int] = (32, 64, 128),
        dim: int = 128,
        units_per_stage: int = 2,
        radius: int = 2,
        temperature: float = 0.1,
        top_k: int = 1024,
        mask_min: float = MASK_MIN_MEAN,
        mask_max: float = MASK_MAX_MEAN,
        implementation: Implementation = "fast",
    ) -> None:
        super().__init__()
        if bands < 1:
            raise ValueError(f"bands must be >= 1, got {bands}")
        if len(channels) != 3 or min(channels) < 1:
            raise ValueError(f"channels must be three positive widths, got {channels}")
        if implementation not in ("fast", "plain"):
            raise ValueError(f"implementation must be 'fast' or 'plain', got {implementation!r}")
        # the constructor arguments, so that a checkpoint can rebuild the network (``hykey_lit.training``)
        self.init_args = {"bands": bands, "channels": list(channels), "dim": dim, "units_per_stage": units_per_stage,
                          "radius": radius, "temperature": temperature, "top_k": top_k, "mask_min": mask_min,
                          "mask_max": mask_max}
        self.bands, self.dim = bands, dim
        self.radius, self.temperature, self.top_k = radius, temperature, top_k
        self.mask_min, self.mask_max = mask_min, mask_max
        self.implementation: Implementation = implementation
        widths = (1, *channels)
        self.stages = nn.ModuleList(
            EncoderStage(widths[i], widths[i + 1], units_per_stage) for i in range(3)
        )
        self.head_conv = nn.Conv2d(sum(channels), dim, kernel_size=3, padding=1)
        self.head_bn = nn.BatchNorm2d(dim)
        self.out_conv = nn.Conv2d(dim, dim + 1, kernel_size=3, padding=1)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Kaiming-normal (fan_out, ReLU) convolutions, zero biases, BN weight 1 / bias 0 (SPEC Part B 3.8)."""
        for module in self.modules():
            if isinstance(module, (nn.Conv2d, nn.Conv3d)):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
                nn.init.zeros_(module.bias)
            elif isinstance(module, (nn.BatchNorm2d, nn.BatchNorm3d)):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)

    def _encode(self, x: Tensor) -> list[Tensor]:
        """Three (B, c_i, H / 2^i, W / 2^i) maps, spectrally averaged."""
        features = []
        if self.implementation == "plain":
            h = x.unsqueeze(1)  # (B, 1, D, H, W)
            for stage in self.stages:
                h = stage(h)
                features.append(h.mean(dim=2))  # AdaptiveAvgPool3d to depth 1
        else:
            h = x.contiguous().unsqueeze(-1)  # band-major channels-last (B, D, H, W, 1)
            for stage in self.stages:
                h = stage.forward_band_major(h)
                features.append(as_nchw(h.mean(dim=1)))
        return features

    def forward(self, x: Tensor, sparse_descriptors: bool = False) -> dict[str, Tensor | HeadDescriptorField]:
        """Dense scores and descriptors.

        Args:
            x: (B, bands, H, W) normalised cube in [0, 1]; any H, W.
            sparse_descriptors: return the descriptors as a ``HeadDescriptorField`` that computes them only
                where they are sampled (training samples ~1,000 points per image; see ``descriptor_field``).
                Same values; the fast implementation only (the plain one returns the dense map).

        Returns:
            ``scores`` (B, 1, H, W) in [0, 1], ``descriptors`` (B, D, H, W) unit norm, both zero where
            ``valid`` (B, 1, H, W) bool is False.
        """
        self._check_input(x)
        h, w = x.shape[-2:]
        valid = intensity_mask(x, self.mask_min, self.mask_max)
        pad_h, pad_w = -h % self.pad_multiple, -w % self.pad_multiple
        padded = F.pad(x, (0, pad_w, 0, pad_h)) if pad_h or pad_w else x
        size = (padded.shape[-2], padded.shape[-1])
        features = self._encode(padded)
        if self.implementation == "plain":
            up = [F.interpolate(f, size=size, mode="bilinear", align_corners=True) for f in features]
            head = F.relu(self.head_bn(self.head_conv(torch.cat(up, dim=1))))
            out = self.out_conv(head)[..., :h, :w]
        else:
            head = self._fast_head(features, size, h, w)
            if sparse_descriptors:
                weight, bias = self.out_conv.weight, self.out_conv.bias
                # the whole map, not its crop + 1: the gradient of a slice is a zero-filled contiguous tensor, and
                # adding it to the channels-last one of the descriptors took 8.7 s at 272x512 (same values)
                logits = conv3x3(head, weight[-1:], bias[-1:])[..., :h, :w]
                field = HeadDescriptorField(head, weight[:-1], bias[:-1], valid)
                return {"scores": torch.sigmoid(logits) * valid.to(logits.dtype), "descriptors": field,
                        "valid": valid}
            out = self.out_conv(head[..., : h + 1, : w + 1])[..., :h, :w]
        validf = valid.to(out.dtype)
        scores = torch.sigmoid(out[:, -1:]) * validf
        descriptors = F.normalize(out[:, :-1], dim=1, eps=1e-12) * validf
        return {"scores": scores, "descriptors": descriptors, "valid": valid}

    def _fast_head(self, features: list[Tensor], size: tuple[int, int], h: int, w: int) -> Tensor:
        """The ReLU'd head map (B, D, rows, cols), channels-last; rows/cols cover the crop plus one."""
        rows, cols = size
        if not self.head_bn.training:
            # In eval the head only needs the padded rows/columns that touch the crop, one per 3x3 conv:
            # cropping early is exact there. Training keeps the full map, since the head's batch statistics
            # are taken over it (as in the reference).
            rows, cols = min(h + 2, rows), min(w + 2, cols)
        weight, bias = self.head_conv.weight, self.head_conv.bias
        folded = not self.head_bn.training and self.head_bn.track_running_stats
        if folded:
            weight, bias = fold_batch_norm(weight, bias, self.head_bn)
        # the 1/2-resolution map is upsampled and convolved; the coarser two are convolved before upsampling
        # (``upsampled_conv``: exact, ~10x fewer operations, but not for the 1/2-resolution map)
        fine, *coarse = features
        weight_fine, *weight_coarse = weight.split([f.shape[1] for f in features], dim=1)
        up = F.interpolate(fine, size=size, mode="bilinear", align_corners=True)[..., :rows, :cols]
        pre = conv3x3(up, weight_fine.contiguous(memory_format=torch.channels_last), bias)
        for f, weight_f in zip(coarse, weight_coarse):
            pre = pre + conv3x3_of_upsampled(f, weight_f, size, (rows, cols))
        return F.relu(pre if folded else self.head_bn(pre), inplace=True)
