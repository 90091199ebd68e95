"""hykey_lit: train, evaluate and sweep HyKey, a hyperspectral keypoint detector and descriptor."""

from .models import HyKeyNet

__all__ = ["HyKeyNet"]
__version__ = "0.1.0"
