"""hykey_lit: train, evaluate and sweep HyKey, a hyperspectral keypoint detector and descriptor."""

import os

# Transparent huge pages for PyTorch's CPU tensors of 2 MB and more (PyTorch's documented switch). The CPU
# training step spends much of its time having the kernel fault in and zero fresh memory for its large
# tensors; in 2 MB pages that runs at 10.7 GB/s against 4.4 GB/s in 4 KB pages here (1 GB tensors), and the
# batched step at 272x512 takes 76 s instead of 98 s. PyTorch reads the variable once, at its first CPU
# allocation, so it is set here, before torch is imported. Opt out with THP_MEM_ALLOC_ENABLE=0; where tensors
# exist before hykey_lit is imported, set it in the environment instead. See docs/decisions.md.
os.environ.setdefault("THP_MEM_ALLOC_ENABLE", "1")

# the composition root: the CPU kernels register with the network, so that the network does not import them
# (docs/architecture.md); the generator registers with the data layer when the data layer first needs it
from . import cpu_backend  # noqa: E402, F401 - after the allocator setting above; registered on import
from .detector import Detector, load_detector  # noqa: E402
from .features import Features, match  # noqa: E402
from .models import HyKeyNet, register_network  # noqa: E402

__all__ = ["Detector", "Features", "HyKeyNet", "load_detector", "match", "register_network"]
__version__ = "0.1.0"
