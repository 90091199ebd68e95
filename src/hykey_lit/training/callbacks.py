"""What a run keeps beside the weights, as Lightning callbacks that ``fit`` switches on (``default_callbacks``):
the random states for an exact resume, the band stats the network was trained with, the test's per-pair table
and the training figures. The LightningModule keeps to steps, losses and metrics."""

from __future__ import annotations

import csv
import random
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import ModelCheckpoint


class ExactResume(L.Callback):
    """Keep the random states in every checkpoint (the training points are drawn from torch's generator) and
    restore them on resume, so that a resumed run continues exactly where the saved one was (Lightning saves
    none). Plain types and tensors only: Lightning reads checkpoints with ``torch.load(weights_only=True)``."""

    def on_save_checkpoint(self, trainer: L.Trainer, pl_module: L.LightningModule, checkpoint: dict[str, Any]) -> None:
        name, keys, pos, has_gauss, gauss = np.random.get_state()
        checkpoint["rng_states"] = {"torch": torch.get_rng_state(),
                                    "numpy": [name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, gauss],
                                    "python": random.getstate()}
        if torch.cuda.is_available() and torch.cuda.is_initialized():
            checkpoint["rng_states"]["cuda"] = torch.cuda.get_rng_state_all()

    def on_load_checkpoint(self, trainer: L.Trainer, pl_module: L.LightningModule, checkpoint: dict[str, Any]) -> None:
        states = checkpoint.get("rng_states")
        if not states:
            return
        torch.set_rng_state(states["torch"])
        name, keys, pos, has_gauss, gauss = states["numpy"]
        np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, gauss))
        random.setstate(states["python"])
        if "cuda" in states and torch.cuda.is_available() and len(states["cuda"]) == torch.cuda.device_count():
            torch.cuda.set_rng_state_all(states["cuda"])


class BandStatsInCheckpoint(L.Callback):
    """The data's per-band normalisation in every checkpoint (``band_stats``), for evaluate, infer and
    ``load_detector``: one normalisation everywhere."""

    def on_save_checkpoint(self, trainer: L.Trainer, pl_module: L.LightningModule, checkpoint: dict[str, Any]) -> None:
        datamodule = getattr(trainer, "datamodule", None)
        if datamodule is None or not hasattr(datamodule, "band_stats"):
            return
        stats = datamodule.band_stats()
        checkpoint["band_stats"] = {"lo": torch.from_numpy(np.asarray(stats.lo, dtype=np.float64)),
                                    "hi": torch.from_numpy(np.asarray(stats.hi, dtype=np.float64)),
                                    "radiometric": bool(datamodule.hparams.radiometric)}


class TestPairTable(L.Callback):
    """Every test pair's values (planar metrics per threshold, pose error) to ``<run>/test_pairs.csv`` and, with
    W&B, a table: any report can resample them without running a model again (the module collects the rows
    in ``test_pairs``; under DDP they are gathered from every rank)."""

    def on_test_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        rows = list(getattr(pl_module, "test_pairs", []))
        if trainer.world_size > 1 and torch.distributed.is_initialized():
            gathered: list[Any] = [None] * trainer.world_size
            torch.distributed.all_gather_object(gathered, rows)
            rows = [r for part in gathered for r in part]
        if not trainer.is_global_zero or not rows:
            return
        rows.sort(key=lambda r: (r["kind"], r["source"], r["scene"], r["frame0"]))
        columns = list(dict.fromkeys(k for r in rows for k in r))
        path = Path(trainer.default_root_dir) / "test_pairs.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)
        from lightning.pytorch.loggers import WandbLogger

        for logger in trainer.loggers:
            if isinstance(logger, WandbLogger):
                logger.log_table(key="test/pairs", columns=columns, data=[[r.get(c) for c in columns] for r in rows])


class TrainingFigures(L.Callback):
    """Match figures of a training batch (``figures.training_figures``) to W&B every
    ``model.image_log_every_n_steps`` steps (0: never), drawn before the step, with the weights it starts from."""

    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        every = int(pl_module.hparams.get("image_log_every_n_steps", 0) or 0)
        if not every or trainer.global_step % every or not trainer.is_global_zero:
            return
        from lightning.pytorch.loggers import WandbLogger

        loggers = [lg for lg in trainer.loggers if isinstance(lg, WandbLogger)]
        if not loggers:
            return
        from .figures import training_figures

        network = pl_module.network
        was_training = network.training
        with torch.no_grad():
            network.eval()
            images = training_figures(network, batch, pl_module.hparams.eval_top_k)
            network.train(was_training)
        for logger in loggers:
            for key, image in images.items():
                logger.log_image(key=f"train/{key}", images=[image], step=trainer.global_step)


class EveryEpochLast(ModelCheckpoint):
    """``ModelCheckpoint`` whose ``last.ckpt`` is the state after every validation. Lightning 2.6 writes it only
    when a top-k checkpoint was written at the same step: a run whose last epoch is not among the best left a
    last.ckpt of an earlier epoch (measured: a 7-epoch demo fit's last.ckpt at step 240 of 280), so that
    ``--ckpt_path last`` repeated epochs. Lightning has no option for it; its own saving method is reused."""

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        super().on_train_epoch_end(trainer, pl_module)
        if self._should_save_on_train_epoch_end(trainer):  # validation every epoch: Lightning saves here
            self._save_last_if_not_saved(trainer)

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        super().on_validation_end(trainer, pl_module)
        if not self._should_save_on_train_epoch_end(trainer):
            self._save_last_if_not_saved(trainer)

    def _save_last_if_not_saved(self, trainer: L.Trainer) -> None:
        # skipped where a checkpoint of this step was written already (Lightning's own test)
        if self.save_last and not self._should_skip_saving_checkpoint(trainer):
            self._save_last_checkpoint(trainer, self._monitor_candidates(trainer))


def default_callbacks() -> list[L.Callback]:
    """The callbacks every ``fit`` run gets."""
    return [ExactResume(), BandStatsInCheckpoint(), TestPairTable(), TrainingFigures()]
