"""A 3x3 convolution whose CPU backward avoids oneDNN's slow channels-last weight gradient.

The fast path keeps features channels-last, where oneDNN's forward and input-gradient kernels are fastest.
Its weight-gradient kernel is not: measured on 2 cores (15 x 96 x 160 x 256 -> 128), the weight gradient
takes 5.1 s channels-last against 2.2 s on contiguous tensors, and the whole backward 6.6 s against 4.0 s.
This function keeps the forward and the input gradient (a transposed convolution) channels-last and takes the
weight and bias gradients from the same library kernel on contiguous copies: 1.5 + 1.5 + 2.2 + 0.4 s (copies).
The numbers are oneDNN's, not ours; on a GPU (cuDNN) and under autocast the plain ``F.conv2d`` is used.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
import torch.nn.functional as F
from torch import Tensor
from torch.autograd.function import FunctionCtx, once_differentiable

_COPY_BYTES = 512 * 2**20


class _Conv3x3(torch.autograd.Function):
    @staticmethod
    def forward(ctx: FunctionCtx, x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
        ctx.save_for_backward(x, weight)
        ctx.has_bias = bias is not None
        return F.conv2d(x, weight, bias, padding=1)

    @staticmethod
    @once_differentiable
    def backward(ctx: FunctionCtx, grad: Tensor) -> tuple[Tensor | None, Tensor | None, Tensor | None]:
        x, weight = ctx.saved_tensors
        grad_x = F.conv_transpose2d(grad, weight, padding=1) if ctx.needs_input_grad[0] else None
        grad_w = grad_b = None
        if ctx.needs_input_grad[1] or ctx.needs_input_grad[2]:
            grad_w, grad_b = conv3x3_weight_grad(grad, x, weight, ctx.has_bias)
        return grad_x, grad_w, grad_b


def conv3x3_weight_grad(grad: Tensor, x: Tensor, weight: Tensor, has_bias: bool) -> tuple[Tensor, Tensor | None]:
    """Weight and bias gradients of ``F.conv2d(x, weight, padding=1)`` from the contiguous oneDNN kernel, in
    chunks of images so that the contiguous copies stay small beside the saved activations."""
    step = max(1, _COPY_BYTES // max((x[0].numel() + grad[0].numel()) * x.element_size(), 1))
    chunks = ((grad[i : i + step], x[i : i + step]) for i in range(0, x.shape[0], step))
    return accumulate_weight_grad(chunks, weight, has_bias)


def accumulate_weight_grad(chunks: Iterable[tuple[Tensor, Tensor]], weight: Tensor, has_bias: bool
                           ) -> tuple[Tensor, Tensor | None]:
    """Sum of the weight (and bias) gradients over (output gradient, input) chunks of one 3x3 convolution."""
    weight_c = weight.contiguous()
    grad_w = grad_b = None
    for grad, x in chunks:
        _, gw, gb = torch.ops.aten.convolution_backward(
            grad.contiguous(), x.contiguous(), weight_c, [weight.shape[0]] if has_bias else None, [1, 1], [1, 1],
            [1, 1], False, [0, 0], 1, [False, True, has_bias])
        grad_w = gw if grad_w is None else grad_w + gw
        if has_bias:
            grad_b = gb if grad_b is None else grad_b + gb
    return grad_w, grad_b


def uses_cpu_backward(x: Tensor, weight: Tensor) -> bool:
    """Whether a convolution of ``x`` should take this module's backward: CPU training, no autocast."""
    return (x.device.type == "cpu" and torch.is_grad_enabled() and not torch.is_autocast_enabled("cpu")
            and (x.requires_grad or weight.requires_grad))


def conv3x3(x: Tensor, weight: Tensor, bias: Tensor | None = None) -> Tensor:
    """``F.conv2d(x, weight, bias, padding=1)``, with the faster CPU backward described above."""
    if not uses_cpu_backward(x, weight):
        return F.conv2d(x, weight, bias, padding=1)
    return _Conv3x3.apply(x, weight, bias)
