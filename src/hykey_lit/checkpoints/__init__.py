"""Checkpoints: reading them without running pickled code, fit's and the released HyKey layout, choosing one
in a folder, and rebuilding the network."""

from .files import (
    CheckpointError,
    LoadedNetwork,
    build_network,
    checkpoint_band_stats,
    checkpoint_layout,
    find_checkpoint,
    load_network,
    network_spec,
    network_weights,
    read_checkpoint,
)
from .reference import hykey_to_reference, reference_checkpoint, reference_to_hykey

__all__ = [
    "CheckpointError", "LoadedNetwork", "build_network", "checkpoint_band_stats", "checkpoint_layout",
    "find_checkpoint", "hykey_to_reference", "load_network", "network_spec", "network_weights", "read_checkpoint",
    "reference_checkpoint", "reference_to_hykey",
]
