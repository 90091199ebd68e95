"""The released HyKey checkpoints' layout (docs/protocol.md, "Released checkpoints"), both ways.

A released file is a Lightning checkpoint of the reference's own module, whose network names its layers
``encoder_blocks.{i}.blocks.{j}.conv.{0: Conv3d, 1: BatchNorm3d}`` and ``conv_head.{0: Conv2d, 1: BatchNorm2d,
3: Conv2d}`` (``conv_head.2`` is the ReLU), with no prefix, and stores its widths as ``c1 c2 c3 dim`` in
``hyper_parameters``. The layers are HyKeyNet's one for one, and the last output channel is the score logit in
both, so the weights map by name alone.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from .errors import CheckpointError

REFERENCE_PREFIX = "encoder_blocks."
_UNIT = re.compile(r"^encoder_blocks\.(\d+)\.blocks\.(\d+)\.conv\.([01])\.(.+)$")
_HEAD = {"conv_head.0.": "head_conv.", "conv_head.1.": "head_bn.", "conv_head.3.": "out_conv."}
# The release's hyper_parameters of a default run (facts of the format; a released file may differ).
REFERENCE_HPARAMS: dict[str, Any] = {
    "input_channels": 16, "learning_rate": 3e-4, "debug_dir": "debug", "use_identity_homography": False,
    "im_size": 512, "c1": 32, "c2": 64, "c3": 128, "dim": 128, "radius": 2, "top_k": 400, "scores_th": 0,
    "n_limit": 5000, "scores_th_eval": 0.2, "n_limit_eval": 5000, "w_pk": 0.5, "w_rp": 1.0, "w_sp": 1.0,
    "w_ds": 5.0, "w_epi": 0.1, "num_blocks": 2, "train_gt_th": 5, "eval_gt_th": 3, "sc_th": 0.1, "temp_det": 0.1,
    "temp_des": 0.1, "temp_rel": 0.1, "norm": 1, "debug_losses": False, "train_sparse": True,
    "enable_planar": True, "enable_nonplanar": True, "np_min_sim": 0.1, "np_ratio": 1.2, "np_sampson_px": 5.0,
    "mask_min_avg": 0.01, "mask_max_avg": 0.95, "use_max_pooling": True, "enable_nonplanar_after_epoch": 0,
}


REFERENCE_MODEL_YAML = "train_hykey.yaml"  # the model YAML of the release's checkpoint folder


def is_reference_state(state: dict[str, Any]) -> bool:
    return any(k.startswith(REFERENCE_PREFIX) for k in state)


def reference_to_hykey(state: dict[str, Tensor]) -> tuple[dict[str, Tensor], list[str]]:
    """(HyKeyNet state dict, reference keys that have no HyKeyNet counterpart)."""
    out, unknown = {}, []
    for key, value in state.items():
        unit = _UNIT.match(key)
        if unit:
            stage, index, layer, rest = unit.groups()
            out[f"stages.{stage}.units.{index}.{'conv' if layer == '0' else 'bn'}.{rest}"] = value
            continue
        head = next((h for h in _HEAD if key.startswith(h)), None)
        if head is None:
            unknown.append(key)
        else:
            out[_HEAD[head] + key[len(head):]] = value
    return out, unknown


def hykey_to_reference(state: dict[str, Tensor]) -> dict[str, Tensor]:
    """HyKeyNet's state dict under the release's names (the inverse of ``reference_to_hykey``)."""
    out = {}
    for key, value in state.items():
        unit = re.match(r"^stages\.(\d+)\.units\.(\d+)\.(conv|bn)\.(.+)$", key)
        if unit:
            stage, index, layer, rest = unit.groups()
            out[f"encoder_blocks.{stage}.blocks.{index}.conv.{0 if layer == 'conv' else 1}.{rest}"] = value
            continue
        head = next((h for h, ours in _HEAD.items() if key.startswith(ours)), None)
        if head is None:
            raise ValueError(f"{key}: not a HyKeyNet weight the release's layout has")
        out[head + key[len(_HEAD[head]):]] = value
    return out


def widths_from_state(state: dict[str, Tensor]) -> dict[str, Any]:
    """HyKeyNet's widths read from the weights' shapes (HyKeyNet's names). The 3D encoder sees the bands as
    its depth, so the shapes do not fix them: 16, the release's input, unless ``input_channels`` says."""
    channels = [int(state[f"stages.{i}.units.0.conv.weight"].shape[0]) for i in range(3)]
    units = len({k.split(".")[3] for k in state if k.startswith("stages.0.units.")})
    return {"bands": 16, "channels": channels, "dim": int(state["out_conv.weight"].shape[0]) - 1,
            "units_per_stage": units}


def network_args(state: dict[str, Tensor], hparams: dict[str, Any], path: Path) -> dict[str, Any]:
    """HyKeyNet's arguments for a released file: the shapes, checked against ``hyper_parameters`` where it
    states the widths (a disagreement means the file was edited: refused with both values)."""
    args = widths_from_state(state)
    stated = {"c1": args["channels"][0], "c2": args["channels"][1], "c3": args["channels"][2], "dim": args["dim"],
              "num_blocks": args["units_per_stage"]}
    for key, value in stated.items():
        if key in hparams and _whole(hparams[key], path, key) != value:
            raise CheckpointError(f"{path}: hyper_parameters.{key} is {hparams[key]} but the weights' shapes say "
                                  f"{value}")
    if "input_channels" in hparams:
        args["bands"] = _whole(hparams["input_channels"], path, "input_channels")
    kinds = {"radius": int, "temp_det": float, "top_k": int, "mask_min_avg": float, "mask_max_avg": float}
    for ours, theirs in (("radius", "radius"), ("temperature", "temp_det"), ("top_k", "top_k"),
                         ("mask_min", "mask_min_avg"), ("mask_max", "mask_max_avg")):
        value = hparams.get(theirs)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            args[ours] = kinds[theirs](value)
    return args


def _whole(value: Any, path: Path, key: str) -> int:
    """A width the file states: a whole number, or the file is refused naming the key."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or \
            value != int(value):
        raise CheckpointError(f"{path}: hyper_parameters.{key} is {value!r:.60}, not a whole number")
    return int(value)


def reference_checkpoint(network: torch.nn.Module, epoch: int = 0, global_step: int = 0,
                         lightning_version: str | None = None) -> dict[str, Any]:
    """A checkpoint dict in the release's layout for a HyKeyNet (its widths in ``hyper_parameters``).

    ``lr_scheduler`` is left out of ``hyper_parameters``: the release pickles a partial of a class from its own
    code, which a file written without that code cannot name; every other key is there, so the file loads
    with ``torch.load(weights_only=True)`` and the reference rebuilds the network from its YAML."""
    import lightning

    init = dict(getattr(network, "init_args", {}))
    state = {k: v.detach().cpu().clone() for k, v in network.state_dict().items()
             if not k.startswith("input_view.")}
    channels = list(init.get("channels", (32, 64, 128)))
    hparams = {**REFERENCE_HPARAMS, "input_channels": int(init.get("bands", 16)), "c1": channels[0],
               "c2": channels[1], "c3": channels[2], "dim": int(init.get("dim", 128)),
               "num_blocks": int(init.get("units_per_stage", 2)), "radius": int(init.get("radius", 2)),
               "temp_det": float(init.get("temperature", 0.1)),
               "mask_min_avg": float(init.get("mask_min", 0.01)), "mask_max_avg": float(init.get("mask_max", 0.95))}
    return {"epoch": epoch, "global_step": global_step,
            "pytorch-lightning_version": lightning_version or lightning.__version__,
            "state_dict": hykey_to_reference(state), "hyper_parameters": hparams, "hparams_name": "kwargs",
            "loops": {}}


def reference_model_yaml(ckpt: dict[str, Any]) -> dict[str, Any]:
    """The release's model YAML for a checkpoint of ``reference_checkpoint``: a ``model:`` mapping of the
    reference module's constructor arguments, from which the reference code builds the network."""
    return {"model": {"model_name": "hykey", **ckpt["hyper_parameters"]}}
