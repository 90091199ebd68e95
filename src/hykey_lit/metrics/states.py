"""Helpers for torchmetrics states."""

from __future__ import annotations

import torch
from torch import Tensor
from torchmetrics.utilities import dim_zero_cat


def concatenated(state: list[Tensor] | Tensor) -> Tensor:
    """A ``dist_reduce_fx="cat"`` state as one float64 tensor: a list in one process, already one tensor after a
    distributed sync."""
    if isinstance(state, list):
        return dim_zero_cat(state).double() if state else torch.zeros(0, dtype=torch.float64)
    return state.reshape(-1).double()
