"""Checkpoint files: reading one safely, choosing one in a folder, rebuilding its network.

Two layouts are read: ``python -m hykey_lit.fit``'s (``state_dict`` under ``network.``, the network's class and
arguments in ``hyper_parameters.network_spec``) and the released HyKey checkpoints' (``reference.py``).
"""

from __future__ import annotations

import pickle
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import torch
from torch import nn

from ..models.registry import UnregisteredNetwork, build_registered, class_path, network_class
from .errors import CheckpointError
from .pickle_guard import RefusedGlobal, contains_stand_ins, guarded_load
from .reference import is_reference_state, network_args, reference_to_hykey

Layout = Literal["hykey_lit", "reference"]
# the release's monitor in a file name: ``.../mean=0.6123.ckpt``; fit's: ``epoch003-score0.6851.ckpt``
_MONITOR_IN_NAME = (re.compile(r"mean=(-?\d+(?:\.\d+)?)\.ckpt$"), re.compile(r"score(-?\d+(?:\.\d+)?)\.ckpt$"))


def find_checkpoint(path: str | Path) -> Path:
    """``path`` itself if it is a file; in a folder (searched recursively: the release's monitor
    ``val/metrics/mean`` makes nested folders), the file whose name holds the best monitor value
    (``mean=<max>.ckpt``, else fit's ``score<max>.ckpt``), else the newest ``.ckpt``."""
    p = Path(path)
    if p.is_file():
        return p
    if not p.exists():
        raise CheckpointError(f"{p}: no such checkpoint file or folder")
    if not p.is_dir():
        raise CheckpointError(f"{p}: not a regular file or a folder")
    try:
        found = sorted(f for f in p.rglob("*.ckpt") if f.is_file())
    except OSError as err:
        raise CheckpointError(f"{p}: cannot search the folder ({err.strerror or err})") from err
    if not found:
        raise CheckpointError(f"{p}: no .ckpt file in the folder or below it")
    for pattern in _MONITOR_IN_NAME:
        scored = [(float(m.group(1)), f.stat().st_mtime, f) for f in found if (m := pattern.search(f.name))]
        if scored:
            return max(scored)[2]
    return max(found, key=lambda f: (f.stat().st_mtime, str(f)))


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu",
                    need_network: bool = True) -> dict[str, Any]:
    """Load a checkpoint file without running pickled code: ``torch.load(weights_only=True)``, and for a file
    that names objects outside it (the released checkpoints' scheduler) the guarded unpickler, which stands in
    for unknown objects and refuses names that could run code. One ``CheckpointError`` for every failure.

    With ``need_network``, the file must be a checkpoint that ``load_network`` can rebuild (either layout)."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: no such checkpoint file")
    try:
        ckpt = torch.load(p, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError:  # names a global outside torch's weights-only list
        try:
            ckpt = guarded_load(p, map_location)
        except RefusedGlobal as err:
            raise CheckpointError(f"{p}: {err}") from None
        except Exception as err:
            raise _unreadable(p, err) from err
    except Exception as err:  # truncated zip, a text file, ...: all unusable here
        raise _unreadable(p, err) from err
    if isinstance(ckpt, dict):
        if not isinstance(ckpt.get("hyper_parameters", {}), dict):
            raise CheckpointError(f"{p}: hyper_parameters is a {type(ckpt['hyper_parameters']).__name__}, not a "
                                  "mapping")
        _check_network_spec(p, ckpt.get("hyper_parameters"))
    if need_network:
        if not isinstance(ckpt, dict) or not isinstance(ckpt.get("state_dict"), dict):
            raise CheckpointError(f"{p}: not a checkpoint of python -m hykey_lit.fit nor a released HyKey "
                                  "checkpoint (it has no state_dict)")
        state = ckpt["state_dict"]
        hparams = ckpt.get("hyper_parameters")
        if not is_reference_state(state) and not (isinstance(hparams, dict) and "network_spec" in hparams):
            raise CheckpointError(f"{p}: not a checkpoint of python -m hykey_lit.fit (no "
                                  "hyper_parameters.network_spec) nor a released HyKey checkpoint (no "
                                  "encoder_blocks.* weights)")
    if isinstance(ckpt, dict) and "state_dict" in ckpt:
        _check_state(p, ckpt["state_dict"])
    return ckpt


def _check_state(path: Path, state: Any) -> None:
    """A state dict maps names to tensors; anything else in it (a stand-in, a list, a string) is refused."""
    if not isinstance(state, dict):
        raise CheckpointError(f"{path}: its state_dict is a {type(state).__name__}, not a mapping of tensors")
    bad = next(((k, v) for k, v in state.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)), None)
    if bad is not None:
        found = contains_stand_ins(bad[1])
        what = found[0] if found else type(bad[1]).__name__
        raise CheckpointError(f"{path}: its state_dict holds objects that are not tensors ({bad[0]!r}: {what})")


def _unreadable(path: Path, err: Exception) -> CheckpointError:
    first = str(err).strip().splitlines()[0] if str(err).strip() else ""
    return CheckpointError(f"{path}: not a readable PyTorch checkpoint (truncated, or another format): "
                           f"{type(err).__name__}: {first[:200]}")


def checkpoint_layout(ckpt: dict[str, Any]) -> Layout:
    return "reference" if is_reference_state(ckpt.get("state_dict", ckpt)) else "hykey_lit"


def network_spec(network: nn.Module) -> dict[str, Any]:
    """class_path + init_args of a network, stored in checkpoints so that they rebuild it."""
    return {"class_path": class_path(type(network)), "init_args": dict(getattr(network, "init_args", {}))}


def build_network(spec: dict[str, Any], where: str = "network_spec",
                  weights: dict[str, torch.Tensor] | None = None) -> nn.Module:
    """The registered network a spec names (``models.registry``: a string from a file is never imported).
    ``where`` names the spec's source in a refusal; ``weights`` bound what the arguments may allocate."""
    try:
        return build_registered(spec, where, weights)
    except UnregisteredNetwork as err:
        raise CheckpointError(str(err)) from None


def _check_network_spec(path: Path, hparams: Any) -> None:
    """A fit checkpoint's ``network_spec`` names a registered network, or the file is refused at once."""
    if not isinstance(hparams, dict) or "network_spec" not in hparams:
        return
    spec = hparams["network_spec"]
    where = f"{path}: hyper_parameters.network_spec"
    if not isinstance(spec, dict):
        raise CheckpointError(f"{where}: a mapping with class_path and init_args was expected, got a "
                              f"{type(spec).__name__}")
    try:
        network_class(spec.get("class_path"), f"{where}.class_path")
    except UnregisteredNetwork as err:
        raise CheckpointError(str(err)) from None
    bad = contains_stand_ins(spec.get("init_args"))
    if bad:
        raise CheckpointError(f"{where}.init_args: holds an object that is not plain data ({bad[0]}): refused")


def network_weights(ckpt: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The network's weights under this project's names, from either layout (or a bare state dict)."""
    state = ckpt.get("state_dict", ckpt) if isinstance(ckpt, dict) else {}
    if is_reference_state(state):
        return reference_to_hykey(state)[0]
    if "state_dict" in ckpt:
        return {k.removeprefix("network."): v for k, v in state.items() if k.startswith("network.")}
    return dict(state)


def checkpoint_band_stats(checkpoint: dict[str, Any], where: str | Path = "the checkpoint"
                          ) -> tuple[Any, bool] | None:
    """(BandStats, radiometric) the checkpoint's network was trained with, or None (a released checkpoint,
    or one older than that record)."""
    from ..data import BandStats

    saved = checkpoint.get("band_stats")
    if saved is None or (isinstance(saved, dict) and not saved):
        return None
    arrays = [saved.get(k) for k in ("lo", "hi")] if isinstance(saved, dict) else []
    usable = len(arrays) == 2 and all(isinstance(a, torch.Tensor) and a.is_floating_point() and a.ndim == 1
                                      and a.numel() >= 1 and bool(torch.isfinite(a).all()) for a in arrays)
    if not usable or arrays[0].shape != arrays[1].shape:
        raise CheckpointError(f"{where}: band_stats must hold two finite float tensors lo and hi of one length "
                              "per band")
    try:
        stats = BandStats(arrays[0].double().numpy(), arrays[1].double().numpy())
    except ValueError as err:
        raise CheckpointError(f"{where}: band_stats: {err}") from None
    return stats, bool(saved.get("radiometric", False))


@dataclass
class LoadedNetwork:
    """A network rebuilt from a checkpoint, with what it was trained on where the file says."""

    network: nn.Module
    path: Path
    layout: Layout
    band_stats: Any | None  # BandStats, or None: the file does not say
    radiometric: bool
    hyper_parameters: dict[str, Any]
    epoch: int = 0  # the file's own record of its epoch (0 where it says none)


def load_network(path: str | Path, map_location: str | torch.device = "cpu") -> LoadedNetwork:
    """Rebuild the network of a checkpoint file or folder (``find_checkpoint``), of either layout."""
    from ..models.spectral_input import SpectralInput

    file = find_checkpoint(path)
    ckpt = read_checkpoint(file, map_location)
    layout = checkpoint_layout(ckpt)
    hparams = {k: v for k, v in (ckpt.get("hyper_parameters") or {}).items()}
    weights = network_weights(ckpt)
    if layout == "reference":
        unknown = reference_to_hykey(ckpt["state_dict"])[1]
        if unknown:
            raise CheckpointError(f"{file}: {len(unknown)} weights of no HyKey layer (first: {unknown[0]})")
        try:
            args = network_args(weights, hparams, file)
        except KeyError as err:
            raise CheckpointError(f"{file}: a released-layout checkpoint without the weight {err}") from None
        except IndexError:
            raise CheckpointError(f"{file}: a released-layout weight without the shape of its layer") from None
        network: nn.Module = build_network({"class_path": "hykey", "init_args": args},
                                           f"{file}: the released network", weights)
    else:
        network = build_network(hparams["network_spec"], f"{file}: hyper_parameters.network_spec", weights)
        if hparams.get("input", "hsi") != "hsi":
            try:
                network.set_input_view(SpectralInput(hparams["input"]))
            except (TypeError, ValueError) as err:
                raise CheckpointError(f"{file}: hyper_parameters.input: {err}") from None
    try:
        network.load_state_dict(weights)
    except RuntimeError as err:
        lines = [line.strip() for line in str(err).splitlines()[1:] if line.strip()]
        raise CheckpointError(f"{file}: its weights do not fit the network it names ({len(lines)} problems, "
                              f"first: {lines[0][:200] if lines else err})") from err
    saved = checkpoint_band_stats(ckpt, file)
    stats, radiometric = saved if saved is not None else (None, False)
    epoch = ckpt.get("epoch")
    epoch = epoch if isinstance(epoch, int) and not isinstance(epoch, bool) and epoch >= 0 else 0
    return LoadedNetwork(network.eval(), file, layout, stats, radiometric, hparams, epoch)


def monitor_in_name(path: str | Path) -> float | None:
    """The monitor value a checkpoint's file name holds (the release's ``mean=``, fit's ``score``), or None."""
    for pattern in _MONITOR_IN_NAME:
        found = pattern.search(Path(path).name)
        if found:
            return float(found.group(1))
    return None
