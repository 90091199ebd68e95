"""Trainer profiles: named sets of precision and torch settings (``fit --profile gpu``)."""

from __future__ import annotations

from typing import Any

import torch

from ..config_checks import ConfigError

PROFILES = {
    # one GPU or many: bf16 autocast (the losses stay float32, see HyKeyLitModule), cuDNN's autotuner for the
    # fixed 272x512 input, TF32 matrix products (the reference trains with matmul precision 'high' too)
    "gpu": {"precision": "bf16-mixed", "cudnn_benchmark": True, "matmul_precision": "high"},
}


def apply_profile(name: str | None, trainer_config: dict[str, Any]) -> None:
    """Apply a trainer profile: its precision where ``trainer.precision`` is not set, and the torch settings."""
    if name is None:
        return
    if name not in PROFILES:
        raise ConfigError(f"--profile {name!r}: the profiles are {sorted(PROFILES)}")
    profile = PROFILES[name]
    if trainer_config.get("precision") is None:
        trainer_config["precision"] = profile["precision"]
    torch.backends.cudnn.benchmark = profile["cudnn_benchmark"]
    torch.set_float32_matmul_precision(profile["matmul_precision"])
