"""The run's loggers' settings: W&B's mode (offline unless the user is logged in) and the code's commit."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path


def wandb_mode() -> str:
    """``WANDB_MODE`` if set; online when the user is logged in (an API key is configured); else offline."""
    if os.environ.get("WANDB_MODE"):
        return os.environ["WANDB_MODE"]
    if os.environ.get("WANDB_API_KEY"):
        return "online"
    netrc = Path.home() / ".netrc"
    if netrc.exists() and "api.wandb.ai" in netrc.read_text(errors="ignore"):
        return "online"
    return "offline"


def git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None
