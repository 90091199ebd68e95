"""A run's result does not depend on where its data came from: generated in its own process or found cached."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
import torch

from hykey_lit.data.pairs import builtin
from hykey_lit.fit import main as fit_main


def test_provisioning_leaves_the_global_random_states_and_threads_alone(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    def careless_writer(folder: Path, preset: str, seed: int) -> None:  # a provider that draws and sets
        random.random(), np.random.rand(3), torch.rand(3)
        torch.manual_seed(999)
        torch.set_num_threads(1)
        folder.mkdir(parents=True)
        (folder / "complete").touch()

    monkeypatch.setattr(builtin, "_provider", builtin.BuiltinProvider(version=0, write=careless_writer))
    threads = torch.get_num_threads()
    torch.manual_seed(5), np.random.seed(5), random.seed(5)
    expected = torch.rand(4), np.random.rand(4), random.random()
    torch.manual_seed(5), np.random.seed(5), random.seed(5)
    builtin.provision(tmp_path / "data", "tiny", 0)
    got = torch.rand(4), np.random.rand(4), random.random()
    assert torch.equal(got[0], expected[0]) and np.array_equal(got[1], expected[1]) and got[2] == expected[2]
    assert torch.get_num_threads() == threads
    assert (tmp_path / "data" / "complete").exists()


@pytest.mark.slow
def test_tiny_fit_trains_the_same_weights_with_data_generated_in_process_or_cached(tmp_path: Path) -> None:
    cache = tmp_path / "cache"

    def weights(run: str) -> dict[str, torch.Tensor]:
        fit_main(["--config", "tiny", "--runs_dir", str(tmp_path / "runs"), "--run_name", run, "--test", "false",
                  "--wandb.enabled", "false", "--data.cache_dir", str(cache), "--trainer.max_epochs", "2"])
        state = torch.load(tmp_path / "runs" / run / "checkpoints" / "last.ckpt", weights_only=False)["state_dict"]
        return state

    generated = weights("generated")  # the first run writes the data in its own process after seeding
    assert (next(cache.glob("synth-tiny-seed0-v*")) / "complete").exists()
    cached = weights("cached")
    assert generated.keys() == cached.keys()
    moved = [k for k in generated if not torch.equal(generated[k], cached[k])]
    assert not moved, f"weights differ: {moved[:5]}"
