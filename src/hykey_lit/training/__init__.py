"""The LightningModule and its figures."""

from ..checkpoints import CheckpointError, build_network, network_spec, read_checkpoint
from .module import HyKeyLitModule

__all__ = ["CheckpointError", "HyKeyLitModule", "build_network", "network_spec", "read_checkpoint"]
