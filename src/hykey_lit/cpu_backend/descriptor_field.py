"""Descriptors of the output convolution, computed only at the pixels that are sampled.

Training reads descriptors at ~1,000 points per image (detections and random points), but the dense path
computes the descriptor channels of HyKey's last 3x3 convolution (128 -> 128) at every pixel: about a third of
the network's forward operations and, with its backward, of the training step. A bilinear sample at a point
only needs the raw descriptors of its four neighbouring pixels, and the raw descriptor of one pixel is the
convolution weight times the 3x3 head patch around it. ``HeadDescriptorField`` evaluates exactly that, so

    HeadDescriptorField(head, w, b, valid).sample(points)
        == sample_descriptors(normalize(conv2d(head, w, b, padding=1)) * valid, points)

up to float rounding, including the gradients to the head, the weights and the point positions. No library
op gathers convolution outputs at arbitrary pixels, hence the hand-written gather.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


class HeadDescriptorField:
    """Lazily evaluated (B, D, h, w) unit descriptor map ``normalize(conv3x3(head)) * valid``.

    Args:
        head: (B, C, R, S) head features, R >= h, S >= w (rows/columns beyond the crop are read by the
            convolution at the crop's last row/column, as in the dense path); zero padding outside.
        weight: (D, C, 3, 3) descriptor part of the output convolution; ``bias`` (D,).
        valid: (B, 1, h, w) bool validity mask; descriptors are zero where it is False.
    """

    def __init__(self, head: Tensor, weight: Tensor, bias: Tensor | None, valid: Tensor) -> None:
        if head.dim() != 4 or weight.shape[1:] != (head.shape[1], 3, 3):
            raise ValueError(f"head (B, C, R, S) and weight (D, C, 3, 3) expected, got {tuple(head.shape)} and "
                             f"{tuple(weight.shape)}")
        self.head, self.weight, self.bias, self.valid = head, weight, bias, valid

    @property
    def shape(self) -> tuple[int, int, int, int]:
        b, _, h, w = self.valid.shape
        return b, self.weight.shape[0], h, w

    def float(self) -> HeadDescriptorField:
        """The same field on a float32 head (as ``Tensor.float``; the losses' precision policy)."""
        return HeadDescriptorField(self.head.float(), self.weight, self.bias, self.valid)

    def split(self, sizes: list[int]) -> list[HeadDescriptorField]:
        """One field per block of images (e.g. the I0 / I1 / I2 views of a batched forward)."""
        heads, valids = torch.split(self.head, sizes), torch.split(self.valid, sizes)
        return [HeadDescriptorField(h, self.weight, self.bias, v) for h, v in zip(heads, valids)]

    def at_pixels(self, image: Tensor, row: Tensor, col: Tensor) -> Tensor:
        """Raw (unnormalised) descriptors at integer pixels: (M,) image index, row, column -> (M, D)."""
        b, c, rows, cols = self.head.shape
        # (B, R, S, C) rows of C channels: a view when the head is channels-last (the fast path's layout)
        flat = self.head.permute(0, 2, 3, 1).reshape(-1, c)
        offsets = torch.arange(-1, 2, device=row.device)
        tap_row = row.view(-1, 1, 1) + offsets.view(1, 3, 1)  # (M, 3, 1): dy outer
        tap_col = col.view(-1, 1, 1) + offsets.view(1, 1, 3)  # (M, 1, 3): dx inner
        inside = (tap_row >= 0) & (tap_row < rows) & (tap_col >= 0) & (tap_col < cols)  # the conv's zero padding
        index = (image.view(-1, 1, 1) * rows + tap_row.clamp(0, rows - 1)) * cols + tap_col.clamp(0, cols - 1)
        patches = flat[index.view(-1)].view(-1, 9, c) * inside.view(-1, 9, 1).to(flat.dtype)
        mix = self.weight.permute(2, 3, 1, 0).reshape(9 * c, -1)  # (dy, dx, C) x D, the patch order
        raw = patches.view(-1, 9 * c) @ mix.to(patches.dtype)
        return raw if self.bias is None else raw + self.bias.to(raw.dtype)

    def sample(self, points: Tensor) -> Tensor:
        """(B, N, 2) pixel (x, y) -> (B, N, D) unit descriptors, as ``sample_descriptors`` on the dense map
        (bilinear, align_corners=True, zero outside the map)."""
        b, n, _ = points.shape
        _, _, h, w = self.valid.shape
        xy = points.to(torch.promote_types(points.dtype, torch.float32))
        base = xy.detach().floor()
        frac = xy - base  # keeps the gradient to the positions, as grid_sample does
        corner_offsets = xy.new_tensor([[0, 0], [1, 0], [0, 1], [1, 1]])  # (x, y) offsets of the 4 neighbours
        corners = (base.unsqueeze(2) + corner_offsets).long()  # (B, N, 4, 2)
        fx, fy = frac[..., 0:1], frac[..., 1:2]
        weights = torch.cat([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], dim=-1)  # (B, N, 4)
        col, row = corners[..., 0], corners[..., 1]
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        col, row = col.clamp(0, w - 1), row.clamp(0, h - 1)
        image = torch.arange(b, device=points.device).view(b, 1, 1).expand_as(col)
        raw = self.at_pixels(image.reshape(-1), row.reshape(-1), col.reshape(-1))
        valid = self.valid[:, 0][image, row, col] & inside  # (B, N, 4)
        unit = F.normalize(raw, dim=-1, eps=1e-12).view(b, n, 4, -1) * valid.unsqueeze(-1).to(raw.dtype)
        blended = (weights.unsqueeze(-1).to(unit.dtype) * unit).sum(2)
        return F.normalize(blended, dim=-1, eps=1e-12)
