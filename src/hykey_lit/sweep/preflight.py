"""Every cell of a sweep checked before anything is queued or run: its config parsed and built (``check_config``),
one line per cell that would fail."""

from __future__ import annotations

from typing import Any

from ..config_checks import ConfigError
from ..training.run import check_config
from .spec import SweepSpec
from .trial_config import trial_config


def config_problems(spec: SweepSpec, scale: str | None, sets: dict[str, Any]) -> list[str]:
    """Each grid cell's (and stage's) config, or the search's base config, parsed and built without running:
    one line per cell that would fail."""

    stages = [(c.name, dict(c.overrides)) for c in spec.cells]
    stages += [(f"{c.name} (then)", {**c.overrides, **c.then}) for c in spec.cells if c.then is not None]
    problems = []
    for name, overrides in stages or [("the base config", {})]:
        try:
            check_config(trial_config(spec, scale, overrides, sets))
        except ConfigError as err:
            problems.append(f"{spec.path}: {name}: {err}")
    return problems
