"""Shared fixtures: deterministic seeds, offline W&B, small synthetic data built once per session."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")
torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)
    np.random.seed(0)


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The `tiny` synthetic preset, generated once per test session."""
    from hykey_lit.synth import generate

    return generate(tmp_path_factory.mktemp("tiny"), "tiny", seed=0, progress=False)
