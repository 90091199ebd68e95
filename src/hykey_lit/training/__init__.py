"""The LightningModule and its figures."""

from .module import CheckpointError, HyKeyLitModule, build_network, network_spec, read_checkpoint

__all__ = ["CheckpointError", "HyKeyLitModule", "build_network", "network_spec", "read_checkpoint"]
