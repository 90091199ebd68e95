"""A NaN/inf loss skips its step, on every rank at once (a rank that skips alone hangs DDP); this many in a row
stop the run, on every rank at once."""

from __future__ import annotations

import lightning as L
import torch
from torch import Tensor

ADVICE = ("Likely causes: the data (NaN or infinite values in a cube, intrinsics or poses; `open_scene` refuses "
          "most such files, `python -m hykey_lit.synth --report` checks synthetic data), a learning rate too high "
          "for the batch (model.lr), or bf16 overflow (trainer.precision 32-true)")


class NonFiniteSkip:
    """``step(module, total, losses)`` returns the loss to backpropagate: ``total`` itself when it is finite on
    every rank, else a zero that reaches every parameter, so that DDP's gradient all-reduce runs as usual (Lightning
    refuses a None loss under DDP); ``after_backward`` then drops those gradients and Adam, which skips parameters
    without a gradient, moves nothing."""

    def __init__(self, max_in_a_row: int) -> None:
        self.max_in_a_row = max_in_a_row
        self.in_a_row = 0
        self.skipped = 0
        self.dropping = False

    def step(self, module: L.LightningModule, total: Tensor | float, losses: dict[str, Tensor]) -> Tensor | None:
        """``total`` to backpropagate, or None when this step is skipped (then use ``zero_loss``)."""
        finite = isinstance(total, Tensor) and bool(torch.isfinite(total))
        if self._all_ranks(module, finite):
            self.in_a_row = 0
            return total  # type: ignore[return-value]
        self.in_a_row += 1
        self.skipped += 1
        module.log("train/nonfinite_steps", float(self.skipped), rank_zero_only=True)
        bad = [n for n, v in losses.items() if not torch.isfinite(v)] if not finite else ["on another rank"]
        if self.in_a_row >= self.max_in_a_row:
            raise RuntimeError(f"the loss was NaN or infinite for {self.in_a_row} steps in a row (terms: {bad}) at "
                               f"global step {module.global_step}. {ADVICE}")
        print(f"warning: non-finite loss (terms {bad}) at step {module.global_step}: step skipped")
        self.dropping = True
        return None

    @staticmethod
    def zero_loss(module: L.LightningModule) -> Tensor:
        return sum((p * 0).sum() for p in module.parameters() if p.requires_grad)  # type: ignore[return-value]

    def after_backward(self, module: L.LightningModule) -> None:
        if self.dropping:
            for p in module.parameters():
                p.grad = None
            self.dropping = False

    @staticmethod
    def _all_ranks(module: L.LightningModule, flag: bool) -> bool:
        """``flag`` and-ed over all ranks (itself with one process)."""
        if module._trainer is None or module.trainer.world_size <= 1:
            return flag
        value = torch.tensor(1.0 if flag else 0.0, device=module.device)
        return bool(module.trainer.strategy.reduce(value, reduce_op="min") > 0.5)
