"""Gradients of 3x3 convolutions (padding 1) on the CPU as one matrix product per block of rows.

The weight gradient is, for each of the 9 kernel taps, the output gradient G (pixels x C_out) times the input
X shifted by that tap (pixels x C_in), summed over all pixels. oneDNN's kernel for it runs at about half the
rate of its forward on this machine (a quarter on channels-last tensors), and nine per-tap products read
both operands nine times from memory. Here the operand with fewer channels is unfolded a block of rows at a
time into its 9 shifted copies (an im2col of a few rows, small enough to stay in cache), and each block adds
one product (9 * C_small x pixels) @ (pixels x C_large) to the gradient: each operand is read once, BLAS runs
at its full rate, and the channels-last tensors are used in place. Measured on 2 cores, 15 cubes at 160x256,
stage 1's second unit (96 -> 32 channels, the largest): 4.4 s (stacked windows, contiguous copies, oneDNN)
-> 2.4 s; the head's 1/2-resolution map (32 -> 128) 1.55 -> 0.74 s, the score channel (128 -> 1) 0.32 -> 0.11 s;
see ``benchmarks/training.py`` for the whole step.

The input gradient of a convolution with few output channels (the score channel, 128 -> 1) is the unfolded
output gradient times the flipped kernel, (pixels x 9 C_out) @ (9 C_out x C_in), written channels-last in place.
oneDNN's transposed convolution of the 1-channel gradient took 0.41 s and returned it contiguous beside the
channels-last descriptor gradient of the same map, and adding the two then took another 1.0 s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import torch
from torch import Tensor

# Rows of the source operand for images [n0, n1) and rows [r0, r1): a (n1 - n0, r1 - r0, W, C) tensor.
RowSource = Callable[[int, int, int, int], Tensor]

_BLOCK_PIXELS = 16384  # pixels per block: the unfolded block is 9 * C_small * 64 KB (19 MB at 32 channels)


def _blocks(n: int, h: int, w: int, pixels: int) -> Iterator[tuple[int, int, int, int]]:
    """(n0, n1, r0, r1) blocks of about ``pixels`` pixels: rows of one image, or several whole images."""
    if h * w >= pixels:
        rows = max(1, pixels // w)
        for i in range(n):
            for r0 in range(0, h, rows):
                yield i, i + 1, r0, min(r0 + rows, h)
    else:
        images = max(1, pixels // (h * w))
        for n0 in range(0, n, images):
            yield n0, min(n0 + images, n), 0, h


def _unfold(src: Tensor, r0: int, r1: int, h: int, out: Tensor) -> None:
    """out[:, y - r0, x, a, b] = pixel (y + a - 1, x + b - 1) of the image (zero outside it), y in [r0, r1).

    ``src`` (n, rows, W, C) holds image rows [max(r0 - 1, 0), min(r1 + 1, h)); ``out`` is (n, r1 - r0, W, 3, 3, C).
    """
    s0, w = max(r0 - 1, 0), src.shape[2]
    for a in range(3):
        y_lo, y_hi = max(r0, 1 - a), min(r1, h + 1 - a)  # output rows whose source row is inside the image
        out[:, : y_lo - r0, :, a].zero_()
        out[:, y_hi - r0 :, :, a].zero_()
        rows = src[:, y_lo + a - 1 - s0 : y_hi + a - 1 - s0]
        for b in range(3):
            x_lo, x_hi = max(0, 1 - b), min(w, w + 1 - b)
            out[:, y_lo - r0 : y_hi - r0, x_lo:x_hi, a, b] = rows[:, :, x_lo + b - 1 : x_hi + b - 1]
        out[:, :, :1, a, 0].zero_()  # column -1: the padding
        out[:, :, w - 1 :, a, 2].zero_()  # column W: the padding


def conv3x3_weight_grad(grad: Tensor, inputs: Tensor | RowSource, in_channels: int, has_bias: bool,
                        block_pixels: int | None = None) -> tuple[Tensor, Tensor | None]:
    """Weight (C_out, C_in, 3, 3) and bias gradients of ``F.conv2d(x, weight, bias, padding=1)``.

    Args:
        grad: output gradient as (N, H, W, C_out), contiguous (a channels-last gradient, permuted).
        inputs: the input x as (N, H, W, C_in) (any strides), or a ``RowSource`` that builds its rows.
        in_channels: C_in.
        has_bias: also return the bias gradient.
        block_pixels: pixels per block (default ``_BLOCK_PIXELS``).
    """
    n, h, w, c_out = grad.shape
    rows_of: RowSource = inputs if callable(inputs) else (lambda n0, n1, r0, r1: inputs[n0:n1, r0:r1])
    unfold_grad = c_out <= in_channels  # unfold the operand with fewer channels
    small, large = (c_out, in_channels) if unfold_grad else (in_channels, c_out)
    acc = grad.new_zeros(9 * small, large)
    buffer: Tensor | None = None
    for n0, n1, r0, r1 in _blocks(n, h, w, block_pixels or _BLOCK_PIXELS):
        h0, h1 = max(r0 - 1, 0), min(r1 + 1, h)  # the block's rows with their one-row halo
        if unfold_grad:
            src, other = grad[n0:n1, h0:h1], rows_of(n0, n1, r0, r1)
        else:
            src, other = rows_of(n0, n1, h0, h1), grad[n0:n1, r0:r1]
        shape = (n1 - n0, r1 - r0, w, 3, 3, small)
        if buffer is None or buffer.numel() < math.prod(shape):
            buffer = grad.new_empty(math.prod(shape))  # reused: blocks after the first fit in it
        unfolded = buffer[: math.prod(shape)].view(shape)
        _unfold(src, r0, r1, h, unfolded)
        acc.addmm_(unfolded.view(-1, 9 * small).t(), other.reshape(-1, large))
    if unfold_grad:
        # tap (a, b) of the unfolded gradient pairs input pixel p with the output gradient at p + (a - 1, b - 1),
        # which is kernel tap (2 - a, 2 - b)
        grad_w = acc.view(3, 3, c_out, in_channels).flip(0, 1).permute(2, 3, 0, 1)
    else:
        grad_w = acc.view(3, 3, in_channels, c_out).permute(3, 2, 0, 1)
    grad_b = grad.sum(dim=(0, 1, 2)) if has_bias else None
    return grad_w.contiguous(), grad_b


def conv3x3_input_grad(grad: Tensor, weight: Tensor, block_pixels: int | None = None) -> Tensor:
    """Input gradient (N, H, W, C_in) of ``F.conv2d(x, weight, padding=1)`` from ``grad`` (N, H, W, C_out),
    contiguous. Worth it where 9 * C_out <= C_in (the unfolded gradient is no larger than the result)."""
    n, h, w, c_out = grad.shape
    c_in = weight.shape[1]
    # input pixel q receives the output gradient at q - (ky - 1, kx - 1) through kernel tap (ky, kx): unfolded
    # tap (a, b) = (2 - ky, 2 - kx)
    kernel = weight.flip(2, 3).permute(2, 3, 0, 1).reshape(9 * c_out, c_in)
    out = grad.new_empty(n, h, w, c_in)
    buffer: Tensor | None = None
    for n0, n1, r0, r1 in _blocks(n, h, w, block_pixels or _BLOCK_PIXELS):
        shape = (n1 - n0, r1 - r0, w, 3, 3, c_out)
        if buffer is None or buffer.numel() < math.prod(shape):
            buffer = grad.new_empty(math.prod(shape))
        unfolded = buffer[: math.prod(shape)].view(shape)
        _unfold(grad[n0:n1, max(r0 - 1, 0) : min(r1 + 1, h)], r0, r1, h, unfolded)
        torch.mm(unfolded.view(-1, 9 * c_out), kernel, out=out[n0:n1, r0:r1].view(-1, c_in))
    return out
