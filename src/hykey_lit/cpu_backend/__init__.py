"""Hand-written CPU kernels for HyKeyNet's training and inference, kept apart from the network.

One entry point, ``hykey_forward``, registered with ``models/kernels.py`` on import, which ``HyKeyNet`` calls for
CPU tensors when its ``implementation`` is ``"auto"`` (the default) or ``"cpu"``; the network does not import
this package (``import hykey_lit`` does). The modules: ``spectral_conv`` (Conv3d as 2D convolutions over band
windows), ``upsampled_conv`` (a 3x3 conv of a bilinearly upsampled map without the upsampled map),
``conv3x3_grads`` and ``cpu_conv`` (blocked-GEMM convolution gradients), ``descriptor_field`` (descriptors
only where sampled) and ``cpu_memory`` (glibc allocator settings for large CPU tensors). Each is exact against
the plain layers (``tests/test_training_kernels.py``, ``tests/test_network.py``).
"""

from ..models.kernels import register_cpu_forward
from .descriptor_field import HeadDescriptorField
from .forward import hykey_forward

register_cpu_forward(hykey_forward)  # the network's one interface to these kernels

__all__ = ["HeadDescriptorField", "hykey_forward"]
