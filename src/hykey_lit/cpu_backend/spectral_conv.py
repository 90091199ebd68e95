"""3x3x3 spectral-stride-2 convolutions run as batched 2D convolutions.

PyTorch's CPU backend runs HyKey's Conv3d layers far below the speed of its 2D kernels (docs/protocol.md, Network notes
that stage 1 holds most of the compute). A Conv3d with kernel (3, 3, 3), stride (2, 1, 1) and padding 1 is
exactly a Conv2d whose input channels are the three neighbouring bands of each output band stacked together,
batched over the output bands; the optimised 2D kernels (oneDNN on CPU, cuDNN on GPU) then run it.

Features on this path are stored "band-major, channels-last": a contiguous (B, D, H, W, C) tensor. Then
- the stacked input of every output band is one copy of contiguous C-runs (the weight is permuted to match),
- each conv reads and writes the channels-last layout its fast kernels prefer, with no reorder,
- BatchNorm3d runs on a (B, C, D, H, W) view of the same memory (channels-last-3d): the module itself, no copy.
Where a cube has one output band (stages 2 and 3) the spectral taps that only read padding are left out of
the stack (``kept_taps``). The stacking has a written-out backward (``_SpectralWindows``), and in CPU
training the stacking and the convolution are one step that saves the smaller input (``_SpectralConv``).
The parameters keep the paper's Conv3d/BatchNorm3d shapes, so checkpoints load into either path.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.autograd.function import FunctionCtx, once_differentiable

from .conv3x3_grads import RowSource, conv3x3_weight_grad
from .cpu_conv import uses_cpu_backward


def as_nchw(x: Tensor) -> Tensor:
    """View a contiguous (N, H, W, C) tensor as (N, C, H, W) in channels-last memory format (no copy)."""
    return x.permute(0, 3, 1, 2)


def as_nhwc(x: Tensor) -> Tensor:
    """Inverse of ``as_nchw``; a copy only when ``x`` is not channels-last."""
    return x.permute(0, 2, 3, 1).contiguous()


def kept_taps(bands: int) -> tuple[int, ...]:
    """The spectral kernel taps (0: band 2d - 1, 1: band 2d, 2: band 2d + 1) that can see a band of a cube with
    ``bands`` bands. With one output band the outer taps read only the zero padding (all of tap 0, and tap 2
    of a one-band cube), so they are dropped: exact, and it skips 1/3 to 2/3 of the work of stages 2 and 3."""
    if bands > 2:
        return (0, 1, 2)
    return (1, 2) if bands == 2 else (1,)


def _fill_windows(windows: Tensor, x: Tensor, taps: tuple[int, ...]) -> Tensor:
    """Write the band windows of ``x`` (B, D, ...) into ``windows`` (B, D_out, T, ...) (any strides)."""
    d, d_out = x.shape[1], windows.shape[1]
    upper = d // 2  # output bands whose band 2d + 1 exists
    for slot, tap in enumerate(taps):
        if tap == 1:
            windows[:, :, slot] = x[:, 0::2]
        elif tap == 0:
            windows[:, 0, slot] = 0
            windows[:, 1:, slot] = x[:, 1 : 2 * d_out - 2 : 2]
        else:
            windows[:, :upper, slot] = x[:, 1::2][:, :upper]
            windows[:, upper:, slot] = 0
    return windows


def _stack(x: Tensor, taps: tuple[int, ...]) -> Tensor:
    """(B, D, H, W, C) -> (B, D_out, H, W, T, C) windows: one copy of the input."""
    b, d, h, w, c = x.shape
    windows = x.new_empty(b, (d - 1) // 2 + 1, h, w, len(taps), c)
    _fill_windows(windows.permute(0, 1, 4, 2, 3, 5), x, taps)
    return windows


def _window_rows(x: Tensor, taps: tuple[int, ...]) -> RowSource:
    """Rows of the stacked windows of ``x`` (B, D, H, W, C), image n = output band n % D_out of cube
    n // D_out, built a block at a time for ``conv3x3_weight_grad`` (the whole stack is 1.5x the input)."""
    d, w, c = x.shape[1], x.shape[3], x.shape[4]
    d_out = (d - 1) // 2 + 1

    def rows(n0: int, n1: int, r0: int, r1: int) -> Tensor:
        out = x.new_empty(n1 - n0, r1 - r0, w, len(taps), c)
        for j, image in enumerate(range(n0, n1)):
            cube, band_out = divmod(image, d_out)
            for slot, tap in enumerate(taps):
                band = 2 * band_out - 1 + tap
                if 0 <= band < d:
                    out[j, :, :, slot] = x[cube, band, r0:r1]
                else:  # the spectral zero padding
                    out[j, :, :, slot] = 0
        return out.view(n1 - n0, r1 - r0, w, len(taps) * c)

    return rows


def _unstack_grad(grad: Tensor, taps: tuple[int, ...], bands: int) -> Tensor:
    """The input gradient of ``_stack``: (B, D_out, H, W, T, C) -> (B, D, H, W, C)."""
    b, d_out, h, w, _, c = grad.shape
    grad_x = grad.new_empty(b, bands, h, w, c)
    grad_x[:, 0::2] = grad[:, :, :, :, taps.index(1)]
    odd = grad_x[:, 1::2]  # band 2d + 1: tap 2 of output band d, tap 0 of output band d + 1
    if odd.shape[1]:
        odd.copy_(grad[:, : bands // 2, :, :, taps.index(2)])
        if 0 in taps:
            odd[:, : d_out - 1] += grad[:, 1:, :, :, taps.index(0)]
    return grad_x


class _SpectralWindows(torch.autograd.Function):
    """The stacking with a written-out backward: autograd of the slice assignments allocates and zero-fills
    a full-size gradient per slice (3 s of a 32 s CPU step)."""

    @staticmethod
    def forward(ctx: FunctionCtx, x: Tensor, taps: tuple[int, ...]) -> Tensor:
        ctx.taps, ctx.bands = taps, x.shape[1]
        return _stack(x, taps)

    @staticmethod
    @once_differentiable
    def backward(ctx: FunctionCtx, grad: Tensor) -> tuple[Tensor, None]:
        return _unstack_grad(grad, ctx.taps, ctx.bands), None


class _SpectralConv(torch.autograd.Function):
    """Stacking + 3x3 conv in one step that saves its (B, D, H, W, C) input rather than the windows (1.5x its
    size, 3.4 GB at 272x512 batch 6 for stage 1): the input is kept anyway, as the previous ReLU's output, and
    the backward stacks it again, a block of rows at a time, for the weight gradient (``conv3x3_grads``).
    CPU training only (``cpu_conv``)."""

    @staticmethod
    def forward(ctx: FunctionCtx, x: Tensor, weight: Tensor, bias: Tensor | None, taps: tuple[int, ...]) -> Tensor:
        ctx.save_for_backward(x, weight)
        ctx.taps, ctx.has_bias = taps, bias is not None
        b, d_out, h, w, t, c = (windows := _stack(x, taps)).shape
        return F.conv2d(as_nchw(windows.view(b * d_out, h, w, t * c)), weight, bias, padding=1)

    @staticmethod
    @once_differentiable
    def backward(ctx: FunctionCtx, grad: Tensor) -> tuple[Tensor | None, Tensor | None, Tensor | None, None]:
        x, weight = ctx.saved_tensors
        b, d, h, w, c = x.shape
        t = len(ctx.taps)
        grad_x = None
        if ctx.needs_input_grad[0]:
            grad_windows = as_nhwc(F.conv_transpose2d(grad, weight, padding=1))
            grad_x = _unstack_grad(grad_windows.view(b, -1, h, w, t, c), ctx.taps, d)
        grad_w = grad_b = None
        if ctx.needs_input_grad[1] or ctx.needs_input_grad[2]:  # the windows stacked again, a block at a time
            grad_w, grad_b = conv3x3_weight_grad(as_nhwc(grad), _window_rows(x, ctx.taps), t * c, ctx.has_bias)
        return grad_x, grad_w, grad_b, None


def spectral_windows(x: Tensor, taps: tuple[int, ...] | None = None) -> Tensor:
    """Stack each output band's input bands as channels.

    Args:
        x: (B, D, H, W, C) band-major channels-last features.
        taps: the spectral taps to stack (default ``kept_taps(D)``).

    Returns:
        (B * D_out, H, W, T * C), D_out = (D - 1) // 2 + 1, T = len(taps); channel i * C + c holds channel c
        of input band 2 * d - 1 + taps[i] (zero outside the cube: Conv3d's spectral padding of 1).
    """
    taps = kept_taps(x.shape[1]) if taps is None else taps
    windows = _SpectralWindows.apply(x, taps)
    b, d_out, h, w, t, c = windows.shape
    return windows.view(b * d_out, h, w, t * c)


def spectral_weight(conv: nn.Conv3d, taps: tuple[int, ...] = (0, 1, 2)) -> Tensor:
    """Conv3d weight (C_out, C, 3, 3, 3) as the matching Conv2d weight (C_out, T * C, 3, 3) of the windows of
    ``taps``, channels-last."""
    weight = conv.weight.transpose(1, 2)[:, list(taps)]  # (C_out, T spectral taps, C, 3, 3)
    weight = weight.reshape(conv.out_channels, -1, *conv.weight.shape[-2:])
    return weight.contiguous(memory_format=torch.channels_last)


def fold_batch_norm(weight: Tensor, bias: Tensor | None, bn: nn.modules.batchnorm._BatchNorm
                    ) -> tuple[Tensor, Tensor]:
    """Weight and bias of a convolution followed by ``bn`` in eval mode, as one convolution (exact up to
    rounding); ``weight`` has output channels first, any trailing shape."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    folded = weight * scale.view(-1, *([1] * (weight.dim() - 1)))
    base = bn.running_mean.neg() if bias is None else bias - bn.running_mean
    return folded, base * scale + bn.bias


def spectral_conv_bn_relu(x: Tensor, conv: nn.Conv3d, bn: nn.Module) -> Tensor:
    """Conv3d(3x3x3, stride (2, 1, 1), pad 1) + BatchNorm3d + ReLU on band-major (B, D, H, W, C).

    In training (or without running statistics) ``bn`` itself is called, on a (B, C, D, H, W) view of the
    convolution's output (channels-last-3d memory, no copy), so that a converted ``SyncBatchNorm`` or any other
    module in its place runs; in eval it is folded into the convolution.
    """
    b = x.shape[0]
    taps = kept_taps(x.shape[1])
    folded = not bn.training and getattr(bn, "track_running_stats", False) and type(bn) in _FOLDABLE
    if not folded:
        weight = spectral_weight(conv, taps)
        if uses_cpu_backward(x, weight):
            out = _SpectralConv.apply(x, weight, conv.bias, taps)
        else:
            out = F.conv2d(as_nchw(spectral_windows(x, taps)), weight, conv.bias, padding=1)
        nhwc = as_nhwc(out)  # a view: the conv's output is channels-last
        cube = nhwc.view(b, -1, *nhwc.shape[1:]).permute(0, 4, 1, 2, 3)  # (B, C, D, H, W), channels-last-3d
        out = F.relu(bn(cube), inplace=True)
        return out.permute(0, 2, 3, 4, 1).contiguous()
    weight, bias = fold_batch_norm(spectral_weight(conv, taps), conv.bias, bn)
    out = F.conv2d(as_nchw(spectral_windows(x, taps)), weight.contiguous(memory_format=torch.channels_last),
                   bias, padding=1)
    out = F.relu(out, inplace=True)
    nhwc = as_nhwc(out)
    return nhwc.view(b, -1, *nhwc.shape[1:])


# eval batch norms that are folded into the preceding convolution (a SyncBatchNorm in eval is one too)
_FOLDABLE = (nn.BatchNorm3d, nn.SyncBatchNorm)
