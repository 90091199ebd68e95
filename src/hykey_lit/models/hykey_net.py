"""HyKeyNet: the HyKey 3D-2D network, layer for layer as docs/protocol.md (Network) states."""

from __future__ import annotations

import warnings
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .base import DenseKeypointNet
from .kernels import SparseDescriptors, cpu_forward
from .masking import MASK_MAX_MEAN, MASK_MIN_MEAN
from .refinement import KeypointRefinement
from .registry import register_network

Implementation = Literal["auto", "plain", "cpu"]
IMPLEMENTATIONS = ("auto", "plain", "cpu")
Upsample = Literal["align-corners", "pixel-centres"]
UPSAMPLE = ("align-corners", "pixel-centres")


class ConvUnit3d(nn.Module):
    """Conv3d (3x3x3, stride (2, 1, 1), padding 1) + BatchNorm3d + ReLU."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv = nn.Conv3d(in_channels, out_channels, kernel_size=3, stride=(2, 1, 1), padding=1)
        self.bn = nn.BatchNorm3d(out_channels)

    def forward(self, x: Tensor) -> Tensor:
        return F.relu(self.bn(self.conv(x)))


class EncoderStage(nn.Module):
    """``units`` ConvUnit3d followed by a (1, 2, 2) spatial max-pool."""

    def __init__(self, in_channels: int, out_channels: int, units: int) -> None:
        super().__init__()
        self.units = nn.ModuleList(
            ConvUnit3d(in_channels if i == 0 else out_channels, out_channels) for i in range(units)
        )

    def convolve(self, x: Tensor) -> Tensor:
        """The units, before the pool (full resolution in the first stage)."""
        for unit in self.units:
            x = unit(x)
        return x

    def forward(self, x: Tensor) -> Tensor:
        return F.max_pool3d(self.convolve(x), kernel_size=(1, 2, 2), stride=(1, 2, 2))


@register_network("hykey", "hykey_lit.HyKeyNet", "hykey_lit.models.HyKeyNet")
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
        mask_min, mask_max: bounds of the intensity validity mask (docs/protocol.md, Normalisation and the validity
        mask).
        upsample: how the encoder's 1/2, 1/4 and 1/8 maps are brought to full resolution: ``"align-corners"``
            (the paper's, ``align_corners=True``: corner pixels on corner pixels, which stretches a map of stride
            s by (s - 1) / 2 px at its edges against the pixels it pooled) or ``"pixel-centres"``
            (``align_corners=False``: every coarse pixel on the centre of the pixels it pooled, so that a shift of
            the input by a multiple of 8 px shifts every map alike; docs/decisions.md, "Pixel-centre upsampling").
        full_resolution: also give the head the first stage's map before its max-pool (c1 channels at full
            resolution, spectrally averaged): the paper's head sees the image at half resolution at best, which
            bounds where its score peaks can sit (docs/decisions.md, "A full-resolution path in the head").
        refine_radius: a learned sub-pixel refinement of the detected keypoints (``models/refinement.py``, after
            Kim et al., ECCV 2024) that moves each keypoint by up to this many px per axis; 0 (the paper's): none.
            It reads the input and the score map around each keypoint and is trained by its own loss
            (``losses/refinement.py``) on detached inputs: the detector trains as it would without it.
        refine_width: the channels of the refinement's hidden layers.
        implementation: ``"auto"`` (default): the hand-written CPU kernels (``hykey_lit.cpu_backend``) for CPU
            tensors, these layers as written (cuDNN, ``torch.compile``) on any other device; ``"plain"``: always
            these layers; ``"cpu"``: always the CPU kernels. Same parameters and outputs (to float rounding), so a
            checkpoint loads under every choice. ``"fast"`` is accepted as another name of ``"cpu"``.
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
        implementation: Implementation = "auto",
        upsample: Upsample = "align-corners",
        full_resolution: bool = False,
        refine_radius: int = 0,
        refine_width: int = 16,
    ) -> None:
        super().__init__()
        if bands < 1:
            raise ValueError(f"bands must be >= 1, got {bands}")
        if len(channels) != 3 or min(channels) < 1:
            raise ValueError(f"channels must be three positive widths, got {channels}")
        if upsample not in UPSAMPLE:
            raise ValueError(f"upsample must be one of {UPSAMPLE}, got {upsample!r}")
        if isinstance(refine_radius, bool) or not isinstance(refine_radius, int) or refine_radius < 0:
            raise ValueError(f"refine_radius must be a whole number of px >= 0 (0: no refinement), got "
                             f"{refine_radius!r}")
        if isinstance(refine_width, bool) or not isinstance(refine_width, int) or refine_width < 1:
            raise ValueError(f"refine_width must be a whole number of channels >= 1, got {refine_width!r}")
        # the constructor arguments, so that a checkpoint can rebuild the network (``hykey_lit.training``)
        self.init_args = {"bands": bands, "channels": list(channels), "dim": dim, "units_per_stage": units_per_stage,
                          "radius": radius, "temperature": temperature, "top_k": top_k, "mask_min": mask_min,
                          "mask_max": mask_max}
        if upsample != "align-corners":  # the paper's network keeps the paper's arguments (and checkpoints)
            self.init_args["upsample"] = upsample
        if full_resolution:
            self.init_args["full_resolution"] = True
        if refine_radius:
            self.init_args["refine_radius"] = refine_radius
            if refine_width != 16:
                self.init_args["refine_width"] = refine_width
        self.upsample, self.full_resolution = upsample, bool(full_resolution)
        self.bands, self.dim = bands, dim
        self.radius, self.temperature, self.top_k = radius, temperature, top_k
        self.mask_min, self.mask_max = mask_min, mask_max
        self.implementation = implementation
        widths = (1, *channels)
        self.stages = nn.ModuleList(EncoderStage(widths[i], widths[i + 1], units_per_stage) for i in range(3))
        head_in = sum(channels) + (channels[0] if full_resolution else 0)
        self.head_conv = nn.Conv2d(head_in, dim, kernel_size=3, padding=1)
        self.head_bn = nn.BatchNorm2d(dim)
        self.out_conv = nn.Conv2d(dim, dim + 1, kernel_size=3, padding=1)
        self.reset_parameters()
        if refine_radius:
            # seeded from the global seed without drawing from it (``KeypointRefinement``)
            self.refinement = KeypointRefinement(bands + 1, refine_radius, refine_width,
                                                 seed=torch.initial_seed() % 2**63)

    @property
    def implementation(self) -> Implementation:
        return self._implementation

    @implementation.setter
    def implementation(self, value: str) -> None:
        if value == "fast":
            warnings.warn('HyKeyNet(implementation="fast") is now "cpu" (the default "auto" picks it on a CPU)',
                          DeprecationWarning, stacklevel=3)
            value = "cpu"
        if value not in IMPLEMENTATIONS:
            raise ValueError(f"implementation must be one of {IMPLEMENTATIONS}, got {value!r}")
        self._implementation = value

    def reset_parameters(self) -> None:
        """Kaiming-normal (fan_out, ReLU) convolutions, zero biases, BN weight 1 / bias 0 (docs/protocol.md,
        Network). The refinement keeps its own initialisation."""
        own = set(self.refinement.modules()) if self.refinement is not None else set()
        for module in self.modules():
            if module in own:
                continue
            if isinstance(module, (nn.Conv2d, nn.Conv3d)):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
                nn.init.zeros_(module.bias)
            elif isinstance(module, (nn.BatchNorm2d, nn.BatchNorm3d)):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)

    def dense(self, padded: Tensor) -> tuple[Tensor, Tensor]:
        """The paper's layers on a padded (B, bands, H', W') cube: score logits and raw descriptors."""
        h = padded.unsqueeze(1)  # (B, 1, D, H, W): the bands are the 3D convolutions' depth
        maps = []
        full = []
        for i, stage in enumerate(self.stages):
            if i == 0 and self.full_resolution:
                h = stage.convolve(h)
                full.append(h.mean(dim=2))
                h = F.max_pool3d(h, kernel_size=(1, 2, 2), stride=(1, 2, 2))
            else:
                h = stage(h)
            maps.append(h.mean(dim=2))  # AdaptiveAvgPool3d to depth 1
        size = (padded.shape[-2], padded.shape[-1])
        corners = self.upsample == "align-corners"
        up = full + [F.interpolate(m, size=size, mode="bilinear", align_corners=corners) for m in maps]
        out = self.out_conv(F.relu(self.head_bn(self.head_conv(torch.cat(up, dim=1)))))
        return out[:, -1:], out[:, :-1]

    def uses_cpu_kernels(self, x: Tensor) -> bool:
        return self.implementation == "cpu" or (self.implementation == "auto" and x.device.type == "cpu")

    def forward(self, x: Tensor, sparse_descriptors: bool = False) -> dict[str, Tensor | SparseDescriptors]:
        """Dense scores and descriptors.

        Args:
            x: (B, bands, H, W) normalised cube in [0, 1]; any H, W.
            sparse_descriptors: with the CPU kernels, return the descriptors as a sparse field (``kernels.py``) that
                computes them only where they are sampled (training samples ~1,000 points per image). Same
                values; the plain layers return the dense map.

        Returns:
            ``scores`` (B, 1, H, W) in [0, 1], ``descriptors`` (B, D, H, W) unit norm, both zero where
            ``valid`` (B, 1, H, W) bool is False.
        """
        kernels = cpu_forward()
        if self.implementation == "cpu" and kernels is None:
            raise RuntimeError('HyKeyNet(implementation="cpu") needs the CPU kernels: import hykey_lit.cpu_backend')
        self._check_input(x)
        padded, valid = self.pad_and_mask(x)
        if self.uses_cpu_kernels(x) and kernels is not None:
            outputs = kernels(self, padded, valid, sparse_descriptors)
        else:
            outputs = self.finish(*self.dense(padded), valid)
        if self.refinement is not None:  # what the refinement reads beside the scores
            outputs["input"] = padded[..., : valid.shape[-2], : valid.shape[-1]]
        return outputs
