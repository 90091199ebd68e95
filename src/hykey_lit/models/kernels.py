"""The one interface between the networks and hand-written kernels (the ALIKED pattern: the network calls one
primitive with a plain-torch fallback and knows nothing of how the primitive is made).

``hykey_lit.cpu_backend`` registers its CPU forward here when the package is imported (``import hykey_lit``
does it); without one, ``HyKeyNet`` runs its plain layers on every device. A primitive returns what
``DenseKeypointNet.finish`` returns, with the descriptors optionally as a *sparse field*: any object with
``sample(points) -> (B, N, D)`` unit descriptors and ``split(sizes)``, which ``dkd.sample_descriptors`` and the
losses use like the dense map.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from torch import Tensor, nn

CpuForward = Callable[[nn.Module, Tensor, Tensor, bool], dict[str, Any]]
_cpu_forward: CpuForward | None = None


class SparseDescriptors(Protocol):
    """Descriptors computed only where they are sampled."""

    def sample(self, points: Tensor) -> Tensor: ...

    def split(self, sizes: list[int]) -> list[SparseDescriptors]: ...


def register_cpu_forward(forward: CpuForward) -> None:
    """Install ``forward(network, padded input, valid mask, sparse_descriptors)`` for CPU tensors."""
    global _cpu_forward
    _cpu_forward = forward


def cpu_forward() -> CpuForward | None:
    return _cpu_forward
