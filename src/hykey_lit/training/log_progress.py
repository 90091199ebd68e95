"""The progress of a fit as plain lines, for a log file: what ``fit`` uses in place of Lightning's bar when stderr is
not a terminal (``fit ... > log.txt``, sweep workers, CI). One line per epoch (its steps, time, loss and
validation score) and, within a long epoch, a line every ``LOG_INTERVAL_S`` seconds at most."""

from __future__ import annotations

import sys
import time
from typing import Any

import lightning as L
from lightning.pytorch.callbacks import ProgressBar

from ..progress import LOG_INTERVAL_S


def _number(value: Any) -> str:
    try:
        return f"{float(value):.4g}"
    except (TypeError, ValueError):
        return str(value)


class LogLines(ProgressBar):
    """A ``ProgressBar`` (so that Lightning adds no bar of its own) that prints lines instead of redrawing."""

    def __init__(self, interval_s: float = LOG_INTERVAL_S) -> None:
        super().__init__()
        self.interval_s = interval_s
        self._enabled = True
        self._epoch_start = self._last = 0.0

    def disable(self) -> None:
        self._enabled = False

    def enable(self) -> None:
        self._enabled = True

    def _print(self, text: str) -> None:
        if self._enabled:
            print(text, file=sys.stderr, flush=True)

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._epoch_start = self._last = time.monotonic()

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        now = time.monotonic()
        if now - self._last >= self.interval_s:
            self._last = now
            loss = trainer.callback_metrics.get("train/loss")
            self._print(f"epoch {trainer.current_epoch}: step {batch_idx + 1}/{self.total_train_batches} "
                        f"({now - self._epoch_start:.0f} s), train/loss {_number(loss)}")

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        metrics = trainer.callback_metrics
        parts = [f"epoch {trainer.current_epoch + 1}/{trainer.max_epochs}: {trainer.num_training_batches} steps in "
                 f"{time.monotonic() - self._epoch_start:.0f} s"]
        parts += [f"{key} {_number(metrics[key])}" for key in ("train/loss", "val/score") if key in metrics]
        self._print(", ".join(parts))

    def on_test_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._test_start = time.monotonic()

    def on_test_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._print(f"test: {sum(trainer.num_test_batches)} batches in {time.monotonic() - self._test_start:.0f} s")
