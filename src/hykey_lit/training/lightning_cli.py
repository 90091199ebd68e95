"""``HyKeyCLI``: LightningCLI with this project's options, run folders, loggers and callbacks built in."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch
from lightning.pytorch import Trainer
from lightning.pytorch.accelerators import CPUAccelerator
from lightning.pytorch.callbacks import EarlyStopping, LearningRateMonitor
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.loggers import CSVLogger, WandbLogger
from lightning.pytorch.plugins.io import CheckpointIO

from ..atomic import AtomicCheckpointIO
from ..cpu_backend.cpu_memory import keep_freed_memory
from ..models.spectral_input import needs_camera_frames
from ..progress import to_terminal
from .callbacks import EveryEpochLast, default_callbacks
from .log_progress import LogLines
from .loggers import wandb_mode
from .profiles import apply_profile
from .run_folder import prepare_run_folder, run_folder


def _reads_camera_frames(kind: str) -> bool:
    try:
        return needs_camera_frames(kind)
    except ValueError:  # the module's own check names the key and the choices
        return False


def trainer_bar_wanted(trainer_config: dict[str, Any]) -> bool:
    """The trainer shows progress (Lightning's default) unless the config switches it off."""
    return trainer_config.get("enable_progress_bar") is not False


class HyKeyCLI(LightningCLI):
    """LightningCLI with run folders, W&B + CSV loggers and the checkpoint callbacks built in.

    ``extra_callbacks`` are added to the trainer's callbacks (the sweeps' pruning callback).
    """

    def __init__(self, *args: Any, extra_callbacks: list[Any] | None = None, check_only: bool = False,
                 **kwargs: Any) -> None:
        self.extra_callbacks = list(extra_callbacks or [])
        self.check_only = check_only
        super().__init__(*args, **kwargs)

    def instantiate_classes(self) -> None:
        if not self.check_only:
            super().instantiate_classes()
            return
        # parse and build the model and data module (their constructors check the values), but no trainer: no
        # run folder, no logger
        self.config_init = self.parser.instantiate_classes(self.config)

    def add_arguments_to_parser(self, parser: Any) -> None:
        # model.input camera reads the RGB camera's frames: the data stack them after the bands
        parser.link_arguments("model.input", "data.with_rgb", compute_fn=_reads_camera_frames)
        parser.add_argument("--run_name", default="demo", help="outputs go to <runs_dir>/<run_name>/")
        parser.add_argument("--runs_dir", default="runs")
        parser.add_argument("--ckpt_path", default=None,
                            help="resume: a checkpoint path, or 'last' for <run>/checkpoints/last.ckpt")
        parser.add_argument("--test", default=True, type=bool, help="test the best checkpoint after fitting")
        parser.add_argument("--overwrite", default=False, type=bool,
                            help="replace an earlier run in <runs_dir>/<run_name>/ (else fit refuses to start there "
                                 "unless it resumes it with --ckpt_path)")
        parser.add_argument("--checkpoint.save_top_k", default=3, type=int)
        parser.add_argument("--early_stopping_patience", default=None, type=int,
                            help="stop after this many validations without val/score improving")
        parser.add_argument("--wandb.project", default="hykey")
        parser.add_argument("--wandb.name", default=None, type=str | None, help="W&B run name (default: run_name)")
        parser.add_argument("--wandb.group", default=None, type=str | None)
        parser.add_argument("--wandb.tags", default=[], type=list[str])
        parser.add_argument("--wandb.job_type", default="train")
        parser.add_argument("--wandb.enabled", default=True, type=bool)
        parser.add_argument("--profile", default=None, type=str | None,
                            help="trainer profile: 'gpu' = bf16-mixed precision (unless trainer.precision is given), "
                                 "cudnn.benchmark on, float32 matmul precision 'high' (TF32); paper.yaml uses it")
        parser.add_argument("--keep_freed_memory", default=False, type=bool,
                            help="on the CPU, keep freed memory for reuse instead of returning it to the system "
                                 "(glibc): ~1.5x faster batched steps at 160x256, but the heap fragments and grows "
                                 "past the step's peak (out of memory at 272x512 on 24 GB)")

    @property
    def run_dir(self) -> Path:
        return run_folder(self.config["runs_dir"], self.config["run_name"])

    def instantiate_trainer(self, **kwargs: Any) -> Trainer:
        run_dir = self.run_dir
        cfg = self.config
        first_process = os.environ.get("LOCAL_RANK", "0") == "0" and os.environ.get("NODE_RANK", "0") == "0"
        if first_process:
            prepare_run_folder(run_dir, resuming=bool(cfg["ckpt_path"]), overwrite=cfg["overwrite"])
        csv_file = run_dir / "csv" / "metrics.csv"
        if cfg["ckpt_path"] and csv_file.exists():
            # Lightning's CSV writer starts metrics.csv afresh: keep the interrupted part beside it
            parts = len(list(csv_file.parent.glob("metrics.part*.csv")))
            csv_file.rename(csv_file.with_name(f"metrics.part{parts + 1}.csv"))
        loggers: list[Any] = [CSVLogger(str(run_dir), name="csv", version="")]
        if cfg["wandb"]["enabled"]:
            mode = wandb_mode()
            wandb = WandbLogger(project=cfg["wandb"]["project"], name=cfg["wandb"]["name"] or cfg["run_name"],
                                save_dir=str(run_dir), group=cfg["wandb"]["group"], tags=list(cfg["wandb"]["tags"]),
                                job_type=cfg["wandb"]["job_type"], offline=mode == "offline",
                                mode=None if mode == "offline" else mode)
            loggers.append(wandb)
        callbacks: list[Any] = [
            *self.extra_callbacks,
            *default_callbacks(),  # exact resume, band stats in checkpoints, the test's per-pair table
            EveryEpochLast(dirpath=str(run_dir / "checkpoints"), monitor="val/score", mode="max",
                          save_top_k=cfg["checkpoint"]["save_top_k"], save_last=True,
                          filename="epoch{epoch:03d}-score{val/score:.4f}", auto_insert_metric_name=False,
                          enable_version_counter=False),  # one last.ckpt per run folder: --ckpt_path last
            LearningRateMonitor(logging_interval="step"),
        ]
        if trainer_bar_wanted(self._get(self.config_init, "trainer", default={})) and not to_terminal():
            callbacks.append(LogLines())  # a log file gets lines, not a redrawn bar (training/log_progress.py)
        if cfg["early_stopping_patience"] is not None:
            callbacks.append(EarlyStopping(monitor="val/score", mode="max", patience=cfg["early_stopping_patience"],
                                           min_delta=0.001))
        trainer_config = {**self._get(self.config_init, "trainer", default={}), **kwargs}
        apply_profile(cfg["profile"], trainer_config)
        if trainer_config.get("logger") is not False:
            trainer_config["logger"] = loggers
        trainer_config["default_root_dir"] = str(run_dir)
        extra = [self._get(self.config_init, c) for c in self._parser(self.subcommand).callback_keys]
        plugins = trainer_config.get("plugins") or []
        plugins = list(plugins) if isinstance(plugins, (list, tuple)) else [plugins]
        if not any(isinstance(p, CheckpointIO) for p in plugins):
            trainer_config["plugins"] = [*plugins, AtomicCheckpointIO()]  # no half-written checkpoint, ever
        trainer = self._instantiate_trainer(trainer_config, extra + callbacks)
        if isinstance(trainer.accelerator, CPUAccelerator) and trainer_config.get("deterministic") is None:
            # index_put_'s accumulating backward adds in thread order on a CPU: one step in a few hundred came out
            # different in the last bits, and a seeded run drifted from its twin (docs/decisions.md). PyTorch's
            # deterministic implementations fix the order; on a GPU `trainer.deterministic` stays the user's call
            torch.use_deterministic_algorithms(True, warn_only=True)
        if cfg["keep_freed_memory"] and isinstance(trainer.accelerator, CPUAccelerator):
            keep_freed_memory()  # once per process; data loader workers fork after it and inherit it
        return trainer
