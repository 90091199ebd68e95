"""The LightningModule and its figures."""

from .module import HyKeyLitModule, build_network, network_spec

__all__ = ["HyKeyLitModule", "build_network", "network_spec"]
