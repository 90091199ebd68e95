"""A 3x3 convolution of a bilinearly upsampled map, computed without the upsampled map.

HyKey's head convolves the concatenation of three encoder maps upsampled to full resolution (1/2, 1/4 and
1/8 resolution, 32 / 64 / 128 channels). The two coarser ones are smooth by construction, and both operations
are linear: the upsampling is separable and acts per channel, so

    conv3x3(U f)[o] = sum_{dy, dx} A_dy (M_{dy,dx} f) B_dx^T

where M_{dy,dx} is the 1x1 channel mix of kernel tap (dy, dx) (done at low resolution), and A_dy / B_dx are
the row / column interpolation matrices shifted by the tap (zero outside: the conv's zero padding). Each
output row of A_dy (column of B_dx) has two neighbouring non-zeros, so the products are taken block by block:
``block`` output rows read a window of ``block / scale + 3`` input rows, one small dense matrix per block
(a batched matmul, BLAS speed). For the 1/4-resolution map that is ~15k operations per output pixel against
147k for the direct convolution, independent of the image size; the result equals the direct computation up
to float rounding. Measured on 2 cores, 15 images at 160x256, forward + backward: 3.8 -> 0.86 s for the 1/4
map, 0.70 -> 0.44 s for the 1/8 map (against the dense interpolation matrices used before). For the
1/2-resolution map the channel mix is 2.25 full-resolution maps of traffic: 3.7 s against 2.2 s direct (an
autograd version of these ops), so that one stays direct.
"""

from __future__ import annotations

import functools

import torch
import torch.nn.functional as F
from torch import Tensor
from torch.autograd.function import FunctionCtx, once_differentiable

_BLOCK = 32  # output rows (columns) per block: windows of 32 / scale + 3 input rows


@functools.lru_cache(maxsize=64)
def _banded_taps(n_in: int, n_full: int, n_keep: int, block: int, align_corners: bool = True
                 ) -> tuple[tuple[int, ...], Tensor]:
    """Block form of the three shifted interpolation matrices (float64, CPU).

    Row r of tap k (k = 0, 1, 2) is row r + k - 1 of the (n_full, n_in) interpolation matrix (``align_corners``
    as ``F.interpolate``'s),
    zero outside [0, n_keep). Returns the first input row that each block of ``block`` output rows reads
    (``starts``) and ``coef`` (blocks, block, window * 3): coef[q, r, 3 * l + k] multiplies input row
    starts[q] + l in tap k for output row q * block + r (rows past n_keep are zero).
    """
    eye = torch.eye(n_in, dtype=torch.float64).unsqueeze(1)
    m = F.interpolate(eye, size=n_full, mode="linear", align_corners=align_corners)[:, 0].T[:n_keep]  # (keep, in)
    zero = m.new_zeros(1, n_in)
    taps = torch.stack([torch.cat([zero, m[:-1]]), m, torch.cat([m[1:], zero])], dim=1)  # (n_keep, 3, n_in)
    blocks = -(-n_keep // block)
    padded = torch.cat([taps, taps.new_zeros(blocks * block - n_keep, 3, n_in)]).view(blocks, block, 3, n_in)
    used = padded.abs().sum(dim=(1, 2)) > 0  # (blocks, n_in): input rows each block reads
    first = torch.where(used.any(1), used.float().argmax(1), 0)
    last = n_in - 1 - used.flip(1).float().argmax(1)
    window = min(n_in, int((last - first).max()) + 1)
    starts = torch.minimum(first, torch.tensor(n_in - window))  # windows stay inside the input
    index = (starts[:, None] + torch.arange(window)).view(blocks, 1, 1, window).expand(-1, block, 3, -1)
    coef = padded.gather(3, index)
    assert torch.allclose(coef.sum(-1), padded.sum(-1)), "an interpolation window misses a neighbour"
    return tuple(starts.tolist()), coef.permute(0, 1, 3, 2).reshape(blocks, block, window * 3)


class _Banded:
    """The block structure of one axis: output block q (rows q * block ... + sizes[q]) reads the window of
    input rows starts[q] ... + window with the (sizes[q], 3 * window) matrix coef[q] (columns (row, tap))."""

    def __init__(self, n_in: int, n_full: int, n_keep: int, block: int, like: Tensor,
                 align_corners: bool = True) -> None:
        starts, coef = _banded_taps(n_in, n_full, n_keep, block, align_corners)
        self.starts, self.block, self.window = starts, block, coef.shape[-1] // 3
        self.sizes = [min(block, n_keep - q * block) for q in range(len(starts))]
        self.coef = coef.to(like)  # (blocks, block, 3 * window), zero rows past n_keep
        # input (row, tap) pairs of every window, in order: rows of a (rows, 3) layout flattened
        self.index = torch.tensor([3 * st + k for st in starts for k in range(3 * self.window)], device=like.device)

    def blocks(self) -> list[tuple[slice, slice, Tensor]]:
        """(output rows, input (row, tap) pairs, matrix) per block."""
        return [(slice(q * self.block, q * self.block + n), slice(3 * st, 3 * (st + self.window)), self.coef[q, :n])
                for q, (st, n) in enumerate(zip(self.starts, self.sizes))]


def _operands(features: Tensor, weight: Tensor) -> tuple[Tensor, Tensor]:
    """(B * h * w, C) pixels (a view of channels-last features) and the per-kernel-row mix [dy]: (C, (dx, O))."""
    c, o = features.shape[1], weight.shape[0]
    return features.permute(0, 2, 3, 1).reshape(-1, c), weight.permute(2, 1, 3, 0).reshape(3, c, 3 * o)


class _ConvOfUpsampled(torch.autograd.Function):
    """Channel mix per kernel row (GEMM); columns: the windows of all blocks gathered and one batched matmul;
    rows (full width, most of the data): per block one batched matmul written straight into its slice of the
    result. Written out because autograd of these ops allocates a zero gradient of a whole operand for every
    slice (measured: ~3x slower at 272x512); nothing is saved but the input."""

    @staticmethod
    def forward(ctx: FunctionCtx, features: Tensor, weight: Tensor, cols_axis: _Banded,  # type: ignore[override]
                rows_axis: _Banded) -> Tensor:
        b, c, h, w = features.shape
        o = weight.shape[0]
        cols, rows = sum(cols_axis.sizes), sum(rows_axis.sizes)
        blocks, block, k = cols_axis.coef.shape
        flat, mix = _operands(features, weight)
        coef_w = cols_axis.coef.expand(b * h, -1, -1, -1).reshape(b * h * blocks, block, k)
        t = features.new_empty(b * h, 3, cols, o)  # t[(b, i), dy, x, o]: columns interpolated per kernel row
        for dy in range(3):
            g = (flat @ mix[dy]).view(b * h, 3 * w, o)  # rows (j, dx)
            windows = g.index_select(1, cols_axis.index).view(b * h * blocks, k, o)
            t[:, dy] = torch.bmm(coef_w, windows).view(b * h, blocks * block, o)[:, :cols]
        t = t.view(b, h * 3, cols * o)  # rows (i, dy)
        out = features.new_empty(b, rows, cols * o)
        for out_rows, in_rows, coef in rows_axis.blocks():
            out[:, out_rows].baddbmm_(coef.expand(b, -1, -1), t[:, in_rows], beta=0.0)
        ctx.save_for_backward(features, weight)
        ctx.axes = cols_axis, rows_axis
        return out.view(b, rows, cols, o)

    @staticmethod
    @once_differentiable
    def backward(ctx: FunctionCtx, grad: Tensor) -> tuple[Tensor | None, Tensor | None, None, None]:
        features, weight = ctx.saved_tensors
        cols_axis, rows_axis = ctx.axes
        b, c, h, w = features.shape
        o = weight.shape[0]
        rows, cols = grad.shape[1], grad.shape[2]
        blocks, block, k = cols_axis.coef.shape
        grad = grad.contiguous().view(b, rows, cols * o)
        grad_t = grad.new_zeros(b, h * 3, cols * o)
        for out_rows, in_rows, coef in rows_axis.blocks():  # overlapping windows add up
            grad_t[:, in_rows].baddbmm_(coef.T.expand(b, -1, -1), grad[:, out_rows])
        grad_t = grad_t.view(b * h, 3, cols, o)
        flat, mix = _operands(features, weight)
        coef_wt = cols_axis.coef.transpose(1, 2).expand(b * h, -1, -1, -1).reshape(b * h * blocks, k, block)
        need_x, need_w = ctx.needs_input_grad[0], ctx.needs_input_grad[1]
        grad_flat, grad_mixes = None, []
        padded = grad.new_zeros(b * h, blocks * block, o)  # columns past ``cols`` stay zero
        for dy in range(3):
            padded[:, :cols] = grad_t[:, dy]
            windows = torch.bmm(coef_wt, padded.view(b * h * blocks, block, o)).view(b * h, blocks * k, o)
            grad_g = grad.new_zeros(b * h, 3 * w, o).index_add_(1, cols_axis.index, windows).view(-1, 3 * o)
            if need_x:
                part = grad_g @ mix[dy].T
                grad_flat = part if grad_flat is None else grad_flat.add_(part)
            if need_w:
                grad_mixes.append(flat.T @ grad_g)
        grad_x = grad_flat.view(b, h, w, c).permute(0, 3, 1, 2) if need_x else None
        grad_mix = torch.stack(grad_mixes).view(3, c, 3, o).permute(3, 1, 0, 2) if need_w else None  # (O,C,dy,dx)
        return grad_x, grad_mix, None, None


def conv3x3_of_upsampled(features: Tensor, weight: Tensor, full_size: tuple[int, int],
                         keep: tuple[int, int], block: int = _BLOCK, align_corners: bool = True) -> Tensor:
    """``conv2d(interpolate(features, full_size, bilinear, align_corners)[..., :rows, :cols], weight, pad=1)``.

    Args:
        features: (B, C, h, w) low-resolution map.
        weight: (O, C, 3, 3) convolution weight (no bias).
        full_size: (H, W) size the map is upsampled to.
        keep: (rows, cols) <= (H, W): the top-left crop that is convolved (its edge is zero-padded).
        block: output rows (columns) per block.
        align_corners: the upsampling's convention (``F.interpolate``'s).

    Returns:
        (B, O, rows, cols), channels-last.
    """
    h, w = features.shape[-2:]
    weight = weight.to(features.dtype)
    cols_axis = _Banded(w, full_size[1], keep[1], block, features, align_corners)
    rows_axis = _Banded(h, full_size[0], keep[0], block, features, align_corners)
    return _ConvOfUpsampled.apply(features, weight, cols_axis, rows_axis).permute(0, 3, 1, 2)
