"""Checks of settings that cannot be meant, raised where the setting is read and naming its config key."""

from __future__ import annotations

from collections.abc import Mapping

from .errors import Refusal


class ConfigError(ValueError, Refusal):
    """A setting that cannot be meant; the message starts with its config key."""


def positive(key: str, value: float | None, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if value is None or value <= 0:
        raise ConfigError(f"{key}: must be > 0, got {value}")


def non_negative(key: str, value: float | None, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if value is None or value < 0:
        raise ConfigError(f"{key}: must be >= 0, got {value}")


def loss_weights(key: str, weights: Mapping[str, float]) -> None:
    """No negative weight, and at least one term on (all 0 trains nothing: the loss is a constant)."""
    negative = {k: v for k, v in weights.items() if v < 0}
    if negative:
        raise ConfigError(f"{key}: weights must be >= 0, got {negative}")
    if not any(v > 0 for v in weights.values()):
        raise ConfigError(f"{key}: every loss weight is 0 ({dict(weights)}): nothing would be trained")


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (argparse names the flag in its error)."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value
