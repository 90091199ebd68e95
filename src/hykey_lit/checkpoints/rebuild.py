"""Rebuilding from a checkpoint: a whole LightningModule of fit's (to resume or test it), or the matching
weights of any checkpoint into a network (``model.init_from``)."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ..errors import Refusal
from .errors import CheckpointError
from .files import build_network, find_checkpoint, network_weights, read_checkpoint


def module_from_checkpoint(cls: type, path: str | Path, map_location: str | torch.device = "cpu") -> Any:
    """``cls`` (a LightningModule taking ``network=`` and its saved hyper-parameters) rebuilt from a checkpoint
    of ``fit``, its network from ``hyper_parameters.network_spec``, every weight loaded strictly."""
    ckpt = read_checkpoint(path, map_location)
    if "network_spec" not in (ckpt.get("hyper_parameters") or {}):
        raise CheckpointError(f"{path}: a released HyKey checkpoint holds weights only (no optimizer, loop or "
                              "config of this project) and cannot be resumed: start from its weights with "
                              "--model.init_from")
    hp = dict(ckpt["hyper_parameters"])
    network = build_network(hp.pop("network_spec"), f"{path}: hyper_parameters.network_spec", network_weights(ckpt))
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "network", "init_from", "compile"}
    args = {k: v for k, v in hp.items() if k in accepted}
    odd = next((k for k, v in args.items() if not _plain(v)), None)
    if odd is not None:
        raise CheckpointError(f"{path}: hyper_parameters.{odd} is a {type(args[odd]).__name__}, not plain data")
    try:
        module = cls(network=network, **args)
    except Exception as err:  # the module's own checks of values read from the file: one line, never a traceback
        kind = "" if isinstance(err, Refusal) else f"{type(err).__name__}: "
        raise CheckpointError(f"{path}: hyper_parameters: {kind}{' '.join(str(err).split())[:200]}") from None
    try:
        module.load_state_dict(ckpt["state_dict"])
    except RuntimeError as err:
        lines = [line.strip() for line in str(err).splitlines()[1:] if line.strip()]
        raise CheckpointError(f"{path}: its weights do not fit the network it names ({len(lines)} problems, "
                              f"first: {lines[0][:200] if lines else err})") from err
    return module


def _plain(value: Any) -> bool:
    """JSON-like: what a fit checkpoint's hyper-parameters hold (no tensors, no stand-ins)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return True
    if isinstance(value, (list, tuple)):
        return all(_plain(v) for v in value)
    return isinstance(value, dict) and all(isinstance(k, str) and _plain(v) for k, v in value.items())


def load_matching_weights(network: nn.Module, path: str | Path) -> tuple[Path, int, int]:
    """Copy the name- and shape-matching weights of a checkpoint file or folder, of fit's or the released
    layout, into ``network``; returns (file, tensors loaded, tensors kept as initialised). A checkpoint of which
    no weight fits is an error: training on from fresh weights is never what ``init_from`` meant (batch-norm
    step counters, which fit any width, do not count)."""
    file = find_checkpoint(path)
    ckpt = read_checkpoint(file, need_network=False)
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"{file}: a checkpoint or a state dict was expected, got a {type(ckpt).__name__}")
    state = {k: v for k, v in network_weights(ckpt).items() if isinstance(v, torch.Tensor)}  # a bare dict's tensors
    own = network.state_dict()
    matching = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
    if not any(not k.endswith("num_batches_tracked") for k in matching):
        shaped = next((f"{k} is {tuple(v.shape)}, here {tuple(own[k].shape)}" for k, v in state.items()
                       if k in own and own[k].shape != v.shape), None)
        total = len(ckpt.get("state_dict", ckpt))
        why = f"first size mismatch: {shaped}" if shaped else f"none of its {total} names is this network's"
        raise CheckpointError(f"{file}: model.init_from matches no tensor of this network ({why}); check "
                              "the network's widths (model.network.init_args)")
    network.load_state_dict(matching, strict=False)
    return file, len(matching), len(own) - len(matching)
