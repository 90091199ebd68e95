"""Evaluation protocols by name: which pairs, how many keypoints, which cubes (docs/protocol.md,
"Evaluation protocols").

- ``paper``: what the paper's text states: 1,024 keypoints, real pairs 25 frames apart, every frame of every
  test scene, float cubes. The default on real data: it is the protocol the paper's tables claim, and
  this project's reading of it (docs/decisions.md).
- ``reference``: the released evaluator as it ran: 400 keypoints, the first 500 frames of each test scene,
  step 25 with the partner on the side of larger motion, demosaiced cubes cast back to whole counts, bf16
  autocast where a GPU runs the network. Numbers set beside the release's own evaluation.
- ``demo``: this project's synthetic demo: 1,024 keypoints, step 6 (the demo data move ~2.5 degrees a frame,
  so 6 frames give a pose change like the real data's 25), every frame. The default on generated data.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Protocol:
    name: str
    top_k: int
    step: int
    frames_per_scene: int | None  # the first N frames of each scene (None: all)
    partner_rule: str  # "forward" or "larger_motion"
    whole_counts: bool
    bf16_autocast: bool  # on a GPU only; a CPU runs float32

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


PROTOCOLS = {
    "paper": Protocol("paper", top_k=1024, step=25, frames_per_scene=None, partner_rule="forward",
                      whole_counts=False, bf16_autocast=False),
    "reference": Protocol("reference", top_k=400, step=25, frames_per_scene=500, partner_rule="larger_motion",
                          whole_counts=True, bf16_autocast=True),
    "demo": Protocol("demo", top_k=1024, step=6, frames_per_scene=None, partner_rule="forward",
                     whole_counts=False, bf16_autocast=False),
}


def default_protocol(data: str | Path) -> str:
    """``demo`` for data this project generated (a ``synth.json`` in a root), else ``paper``."""
    from .benchmark import dataset_roots

    roots = dataset_roots(data)
    for root in roots.values():
        meta = Path(root) / "synth.json"
        if meta.is_file():
            try:
                json.loads(meta.read_text())
            except (OSError, ValueError):
                continue
            return "demo"
    return "paper"


def resolve_protocol(name: str | None, data: str | Path, **overrides: Any) -> Protocol:
    """The named protocol (default ``default_protocol``) with any explicit flag (not None) in its place; the
    result's name says so (``paper+top_k``) when a value was overridden."""
    base = PROTOCOLS[name or default_protocol(data)]
    changed = {k: v for k, v in overrides.items() if v is not None and getattr(base, k) != v}
    if not changed:
        return base
    return replace(base, name=base.name + "".join(f"+{k}" for k in sorted(changed)), **changed)
