"""A 3x3 convolution whose CPU backward avoids oneDNN's slow channels-last weight gradient.

The fast path keeps features channels-last, where oneDNN's forward and input-gradient kernels are fastest.
Its weight-gradient kernel is not: measured on 2 cores (15 x 96 x 160 x 256 -> 128), the weight gradient
takes 5.1 s channels-last against 2.2 s on contiguous tensors (plus the copies). This function keeps the
forward and the input gradient (a transposed convolution) channels-last and takes the weight and bias
gradients from ``conv3x3_grads`` on the channels-last tensors in place (the head's 1/2-resolution map,
15 x 32 x 160 x 256 -> 128: 1.55 s with oneDNN on contiguous copies, 0.74 s), and the input gradient of a
convolution with few output channels from there too (channels-last, as the input). On a GPU (cuDNN) and under
autocast the plain ``F.conv2d`` is used.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torch.autograd.function import FunctionCtx, once_differentiable

from .conv3x3_grads import conv3x3_input_grad, conv3x3_weight_grad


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
        grad_nhwc = grad.permute(0, 2, 3, 1).contiguous()  # a view when the gradient is channels-last
        grad_x = grad_w = grad_b = None
        if ctx.needs_input_grad[0]:
            if 9 * weight.shape[0] <= weight.shape[1]:  # few output channels (the score channel)
                grad_x = conv3x3_input_grad(grad_nhwc, weight).permute(0, 3, 1, 2)
            else:
                grad_x = F.conv_transpose2d(grad, weight, padding=1)
        if ctx.needs_input_grad[1] or ctx.needs_input_grad[2]:
            grad_w, grad_b = conv3x3_weight_grad(grad_nhwc, x.permute(0, 2, 3, 1), x.shape[1], ctx.has_bias)
        return grad_x, grad_w, grad_b


def uses_cpu_backward(x: Tensor, weight: Tensor) -> bool:
    """Whether a convolution of ``x`` should take this module's backward: CPU training, no autocast."""
    return (x.device.type == "cpu" and torch.is_grad_enabled() and not torch.is_autocast_enabled("cpu")
            and (x.requires_grad or weight.requires_grad))


def conv3x3(x: Tensor, weight: Tensor, bias: Tensor | None = None) -> Tensor:
    """``F.conv2d(x, weight, bias, padding=1)``, with the faster CPU backward described above."""
    if not uses_cpu_backward(x, weight):
        return F.conv2d(x, weight, bias, padding=1)
    return _Conv3x3.apply(x, weight, bias)
