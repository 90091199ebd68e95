"""Report the monitor to Optuna after every validation and stop a trial the pruner gives up on.

Hand-written (a dozen lines) rather than ``optuna-integration``'s callback: that is one more package whose
Lightning version pins must follow ours, for a report + should_prune call."""

from __future__ import annotations

import warnings

import lightning.pytorch as pl
import optuna


class OptunaPruning(pl.Callback):
    def __init__(self, trial: optuna.Trial, monitor: str = "val/score") -> None:
        self.trial = trial
        self.monitor = monitor

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if trainer.sanity_checking or self.monitor not in trainer.callback_metrics:
            return
        value = float(trainer.callback_metrics[self.monitor])
        step = trainer.current_epoch
        with warnings.catch_warnings():  # a resumed trial re-reports an epoch; Optuna keeps the first value
            warnings.simplefilter("ignore")
            self.trial.report(value, step)
        if self.trial.should_prune():
            raise optuna.TrialPruned(f"epoch {step}: {self.monitor} = {value:.4f} below the median of earlier trials")
