"""HyKeyNet's forward through the CPU kernels: the same layers and parameters, the same outputs (to float
rounding), run the way a 2-core CPU runs them fastest.

- The 3x3x3, spectral-stride-2 Conv3d units run as 2D convolutions over stacked band windows, band-major and
  channels-last (``spectral_conv``); the encoder's batch norms are the modules themselves, called on a
  channels-last-3d view, so ``SyncBatchNorm`` conversion reaches them; in eval they are folded into the convs.
- The head convolves the 1/4 and 1/8 maps before upsampling them (``upsampled_conv``), crops early in eval,
  and its 3x3 convolutions take their weight gradients from blocked matrix products (``cpu_conv``).
- In training the descriptors can be a ``HeadDescriptorField``: computed only where they are sampled.

``HyKeyNet(implementation="auto")`` (the default) takes this path for CPU tensors; on CUDA the plain layers
(cuDNN, ``torch.compile``) run. Only this package knows these kernels; the network does not.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import Tensor

from .cpu_conv import conv3x3
from .descriptor_field import HeadDescriptorField
from .spectral_conv import as_nchw, as_nhwc, fold_batch_norm, spectral_conv_bn_relu
from .upsampled_conv import conv3x3_of_upsampled

if TYPE_CHECKING:  # the network imports this module, not the other way round
    from ..models.hykey_net import EncoderStage, HyKeyNet


def encode_band_major(stages: list[EncoderStage], padded: Tensor, full_resolution: bool = False) -> list[Tensor]:
    """The three spectrally averaged encoder maps (B, c_i, H / 2^i, W / 2^i), channels-last; with
    ``full_resolution`` first the first stage's map before its pool (B, c_1, H, W)."""
    features = []
    h = padded.contiguous().unsqueeze(-1)  # band-major channels-last (B, D, H, W, 1)
    for i, stage in enumerate(stages):
        for unit in stage.units:
            h = spectral_conv_bn_relu(h, unit.conv, unit.bn)
        if i == 0 and full_resolution:
            features.append(as_nchw(h.mean(dim=1)))
        b = h.shape[0]
        pooled = as_nhwc(F.max_pool2d(as_nchw(h.flatten(0, 1)), kernel_size=2, stride=2))
        h = pooled.view(b, -1, *pooled.shape[1:])
        features.append(as_nchw(h.mean(dim=1)))  # AdaptiveAvgPool3d to depth 1
    return features


def head_map(net: HyKeyNet, features: list[Tensor], size: tuple[int, int], h: int, w: int) -> Tensor:
    """The ReLU'd head map (B, D, rows, cols), channels-last; rows/cols cover the crop plus one."""
    rows, cols = size
    if not net.head_bn.training:
        # In eval the head only needs the padded rows/columns that touch the crop, one per 3x3 conv: cropping
        # early is exact there. Training keeps the full map, since the head's batch statistics are taken over it.
        rows, cols = min(h + 2, rows), min(w + 2, cols)
    weight, bias = net.head_conv.weight, net.head_conv.bias
    folded = not net.head_bn.training and net.head_bn.track_running_stats
    if folded:
        weight, bias = fold_batch_norm(weight, bias, net.head_bn)
    # the 1/2-resolution map is upsampled and convolved; the coarser two are convolved before upsampling
    # (``upsampled_conv``: exact, ~10x fewer operations, but not for the 1/2-resolution map); a full-resolution
    # map (``full_resolution``) is convolved as it is
    weights = weight.split([f.shape[1] for f in features], dim=1)
    full, (fine, *coarse) = features[:-3], features[-3:]
    weight_full, (weight_fine, *weight_coarse) = weights[:-3], weights[-3:]
    corners = net.upsample == "align-corners"
    up = F.interpolate(fine, size=size, mode="bilinear", align_corners=corners)[..., :rows, :cols]
    pre = conv3x3(up, weight_fine.contiguous(memory_format=torch.channels_last), bias)
    for f, weight_f in zip(full, weight_full):
        pre = pre + conv3x3(f[..., :rows, :cols].contiguous(memory_format=torch.channels_last),
                            weight_f.contiguous(memory_format=torch.channels_last), None)
    for f, weight_f in zip(coarse, weight_coarse):
        pre = pre + conv3x3_of_upsampled(f, weight_f, size, (rows, cols), align_corners=corners)
    return F.relu(pre if folded else net.head_bn(pre), inplace=True)


def hykey_forward(net: HyKeyNet, padded: Tensor, valid: Tensor, sparse_descriptors: bool = False
                  ) -> dict[str, Tensor | HeadDescriptorField]:
    """``HyKeyNet.forward`` after the input checks, mask and padding: (B, bands, H', W') padded cube and the
    (B, 1, H, W) validity mask of the unpadded one -> the network's outputs (see ``HyKeyNet.forward``)."""
    h, w = valid.shape[-2:]
    size = (padded.shape[-2], padded.shape[-1])
    head = head_map(net, encode_band_major(net.stages, padded, net.full_resolution), size, h, w)
    if sparse_descriptors:
        weight, bias = net.out_conv.weight, net.out_conv.bias
        # the whole map, not its crop + 1: the gradient of a slice is a zero-filled contiguous tensor, and adding
        # it to the channels-last one of the descriptors took 8.7 s at 272x512 (same values)
        logits = conv3x3(head, weight[-1:], bias[-1:])[..., :h, :w]
        field = HeadDescriptorField(head, weight[:-1], bias[:-1], valid)
        return {"scores": torch.sigmoid(logits) * valid.to(logits.dtype), "descriptors": field, "valid": valid}
    out = net.out_conv(head[..., : h + 1, : w + 1])
    return net.finish(out[:, -1:], out[:, :-1], valid)
