"""Run by ``tests/test_training.py``: a 2-process (gloo, CPU) ``fit`` on the tiny data in which rank 1's loss is
NaN at one step. Lightning's DDP launcher runs this file again for rank 1; each rank writes what it ended with
(parameters, skipped steps, validation metrics) to OUT/rank<r>.pt.

    python tests/_ddp_fit.py OUT ROBOTIC_ROOT INVIVO_ROOT
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import torch
from lightning.pytorch import Callback

from hykey_lit.fit import run_fit
from hykey_lit.training import HyKeyLitModule

NAN_STEP = 1
_compute_losses = HyKeyLitModule.compute_losses


def compute_losses_with_a_nan(self: HyKeyLitModule, batch: dict[str, Any], epi_weight: float) -> dict:
    losses = _compute_losses(self, batch, epi_weight)
    if self.global_rank == 1 and self.global_step == NAN_STEP:
        losses["desc"] = losses["desc"] * float("nan")
    return losses


class WriteFinalState(Callback):
    def __init__(self, out: Path) -> None:
        self.out = out

    def on_fit_end(self, trainer: Any, pl_module: HyKeyLitModule) -> None:
        state = {"parameters": {k: v.detach().clone() for k, v in pl_module.network.named_parameters()},
                 "nonfinite_steps": pl_module.nonfinite_steps, "global_step": trainer.global_step,
                 "world_size": trainer.world_size,
                 "val": {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}}
        torch.save(state, self.out / f"rank{trainer.global_rank}.pt")


def main(out: str, robotic: str, invivo: str) -> None:
    HyKeyLitModule.compute_losses = compute_losses_with_a_nan
    run_fit(["--config", "tiny", "--runs_dir", out, "--run_name", "ddp", "--wandb.enabled", "false", "--test", "false",
             "--trainer.devices", "2", "--trainer.strategy", "ddp", "--trainer.accelerator", "cpu",
             "--data.robotic_root", robotic, "--data.invivo_root", invivo, "--data.frames_per_epoch", "24"],
            callbacks=[WriteFinalState(Path(out))], announce=False)


if __name__ == "__main__":
    main(*sys.argv[1:4])
