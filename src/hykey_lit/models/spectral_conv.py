"""3x3x3 spectral-stride-2 convolutions run as batched 2D convolutions.

PyTorch's CPU backend runs HyKey's Conv3d layers far below the speed of its 2D kernels (SPEC Part B 3 notes
that stage 1 holds most of the compute). A Conv3d with kernel (3, 3, 3), stride (2, 1, 1) and padding 1 is
exactly a Conv2d whose input channels are the three neighbouring bands of each output band stacked together,
batched over the output bands; the optimised 2D kernels (oneDNN on CPU, cuDNN on GPU) then run it.

Features on this path are stored "band-major, channels-last": a contiguous (B, D, H, W, C) tensor. Then
- the stacked input of every output band is one copy of contiguous C-runs (the weight is permuted to match),
- each conv reads and writes the channels-last layout its fast kernels prefer, with no reorder,
- BatchNorm3d is a 2D batch norm over (B * D, C, H, W): the same statistics over (B, D, H, W).
The parameters keep the paper's Conv3d/BatchNorm3d shapes, so checkpoints load into either path.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def as_nchw(x: Tensor) -> Tensor:
    """View a contiguous (N, H, W, C) tensor as (N, C, H, W) in channels-last memory format (no copy)."""
    return x.permute(0, 3, 1, 2)


def as_nhwc(x: Tensor) -> Tensor:
    """Inverse of ``as_nchw``; a copy only when ``x`` is not channels-last."""
    return x.permute(0, 2, 3, 1).contiguous()


def spectral_windows(x: Tensor) -> Tensor:
    """Stack each output band's three input bands as channels.

    Args:
        x: (B, D, H, W, C) band-major channels-last features.

    Returns:
        (B * D_out, H, W, 3 * C), D_out = (D - 1) // 2 + 1; channel k * C + c holds channel c of input band
        2 * d - 1 + k (zero outside the cube: Conv3d's spectral padding of 1).
    """
    b, d, h, w, c = x.shape
    d_out = (d - 1) // 2 + 1
    # Filled slice by slice: one copy of the input, where pad + unfold + reshape would make two.
    windows = x.new_empty(b, d_out, h, w, 3, c)
    windows[:, :, :, :, 1] = x[:, 0::2]
    windows[:, 0, :, :, 0] = 0
    windows[:, 1:, :, :, 0] = x[:, 1 : 2 * d_out - 2 : 2]
    upper = d // 2  # output bands whose band 2d + 1 exists
    windows[:, :upper, :, :, 2] = x[:, 1::2][:, :upper]
    windows[:, upper:, :, :, 2] = 0
    return windows.view(b * d_out, h, w, 3 * c)


def spectral_weight(conv: nn.Conv3d) -> Tensor:
    """Conv3d weight (C_out, C, 3, 3, 3) as the matching Conv2d weight (C_out, 3 * C, 3, 3), channels-last."""
    weight = conv.weight.transpose(1, 2).reshape(conv.out_channels, -1, *conv.weight.shape[-2:])
    return weight.contiguous(memory_format=torch.channels_last)


def fold_batch_norm(weight: Tensor, bias: Tensor | None, bn: nn.modules.batchnorm._BatchNorm
                    ) -> tuple[Tensor, Tensor]:
    """Weight and bias of a convolution followed by ``bn`` in eval mode, as one convolution (exact up to
    rounding); ``weight`` has output channels first, any trailing shape."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    folded = weight * scale.view(-1, *([1] * (weight.dim() - 1)))
    base = bn.running_mean.neg() if bias is None else bias - bn.running_mean
    return folded, base * scale + bn.bias


def spectral_conv_bn_relu(x: Tensor, conv: nn.Conv3d, bn: nn.BatchNorm3d) -> Tensor:
    """Conv3d(3x3x3, stride (2, 1, 1), pad 1) + BatchNorm3d + ReLU on band-major (B, D, H, W, C).

    In training (or without running statistics) the batch norm uses batch statistics over (B, D, H, W) and
    updates the running ones exactly as nn.BatchNorm3d does; in eval it is folded into the convolution.
    """
    b = x.shape[0]
    windows = as_nchw(spectral_windows(x))
    if bn.training or not bn.track_running_stats:
        out = F.conv2d(windows, spectral_weight(conv), conv.bias, padding=1)
        momentum = 0.0 if bn.momentum is None else bn.momentum
        if bn.training and bn.track_running_stats and bn.num_batches_tracked is not None:
            bn.num_batches_tracked.add_(1)
            if bn.momentum is None:  # cumulative moving average, as nn.BatchNorm
                momentum = 1.0 / float(bn.num_batches_tracked)
        out = F.batch_norm(out, bn.running_mean, bn.running_var, bn.weight, bn.bias, True, momentum, bn.eps)
    else:
        weight, bias = fold_batch_norm(spectral_weight(conv), conv.bias, bn)
        out = F.conv2d(windows, weight.contiguous(memory_format=torch.channels_last), bias, padding=1)
    out = F.relu(out, inplace=True)
    nhwc = as_nhwc(out)
    return nhwc.view(b, -1, *nhwc.shape[1:])
