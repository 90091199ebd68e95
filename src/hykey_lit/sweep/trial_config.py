"""A trial's complete fit config as a dict: the base config of a scale, then the sweep's ``fixed`` overrides, its
per-scale overrides, the cell's (or sampled) overrides and the command line's ``--set``, in that order."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from ..configs import packaged_config
from .spec import SCALES, SweepSpec, scale_label


def set_dotted(config: dict[str, Any], key: str, value: Any) -> None:
    """``set_dotted(cfg, "model.weights.epi", 0)``; a mapping value is merged into an existing mapping, except
    that a mapping naming another ``class_path`` replaces it (another class: the old one's ``init_args`` are not
    its arguments).

    Written here: jsonargparse merges namespaces, but turning a plain dict into one (``dict_to_namespace``) is
    deprecated since 4.43, and parsing the overrides against the fit's types would import and call their
    ``class_path`` values while a sweep only records them (sweep/sweep_file.py). The fit's LightningCLI parses the
    merged config."""
    node = config
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if not isinstance(child, dict):
            child = {}
            node[part] = child
        node = child
    last = parts[-1]
    old = node.get(last)
    other_class = isinstance(value, dict) and isinstance(old, dict) and "class_path" in value and \
        value["class_path"] != old.get("class_path")
    if isinstance(value, dict) and isinstance(old, dict) and not other_class:
        merged = copy.deepcopy(node[last])
        for k, v in value.items():
            set_dotted(merged, str(k), v)
        node[last] = merged
    else:
        node[last] = copy.deepcopy(value)


def get_dotted(config: dict[str, Any], key: str, default: Any = None) -> Any:
    node: Any = config
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def base_config(spec: SweepSpec, scale: str | None) -> tuple[dict[str, Any], str]:
    """The base config and the scale it stands for (``--scale`` wins over the file's ``base``)."""
    name = scale or spec.base
    if name in SCALES:
        path = Path(packaged_config(name))
    else:
        path = spec.path.parent / name if (spec.path.parent / name).is_file() else Path(name)
    config = yaml.safe_load(path.read_text()) or {}
    return config, scale_label(spec, scale)


def parse_sets(items: list[str]) -> dict[str, Any]:
    """``--set trainer.max_epochs=2 --set model.weights={pk: 0}``: values are YAML."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE (a dotted config key, a YAML value)")
        key, value = item.split("=", 1)
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as err:
            reason = " ".join(str(err).split())[:150]
            raise ValueError(f"--set {item!r}: the value is not valid YAML ({reason})") from None
    return out


def trial_config(spec: SweepSpec, scale: str | None, overrides: dict[str, Any],
                 sets: dict[str, Any] | None = None) -> dict[str, Any]:
    config, scale_name = base_config(spec, scale)
    layers = [spec.fixed, spec.scales.get(scale_name, {}), overrides, sets or {}]
    for layer in layers:
        for key, value in layer.items():
            set_dotted(config, key, value)
    if spec.trial_minutes is not None:  # the budget is the file's: no override lifts it
        set_dotted(config, "trainer.max_time", max_time(spec.trial_minutes))
    return config


def max_time(minutes: float) -> str:
    """Lightning's ``max_time`` (DD:HH:MM:SS) of a budget in minutes, to the second."""
    seconds = max(1, round(minutes * 60))
    return f"{seconds // 86400:02d}:{seconds // 3600 % 24:02d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"
