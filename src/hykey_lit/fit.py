"""``python -m hykey_lit.fit``: train, then test the best checkpoint and print the test table.

With no arguments it runs ``configs/demo.yaml``: the built-in synthetic data (generated once into a cache
folder), a CPU-sized network, a few minutes on a laptop, W&B offline. ``--config paper.yaml`` (a packaged
config name or any path) runs the paper's recipe. Every option can be overridden (``--model.weights.epi 0``,
``--data.batch_size 8``); ``--print_config`` shows the resolved configuration.

All outputs of a run go under ``<runs_dir>/<run_name>/``: checkpoints (best k by ``val/score`` and
``last.ckpt``), the resolved config, the W&B offline run, CSV logs and the test metrics table.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import warnings
from argparse import ArgumentError
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from lightning.fabric.utilities.exceptions import MisconfigurationException
from lightning.pytorch import Trainer
from lightning.pytorch.accelerators import CPUAccelerator
from lightning.pytorch.callbacks import EarlyStopping, LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.loggers import CSVLogger, WandbLogger
from lightning.pytorch.plugins.io import CheckpointIO

from .atomic import AtomicCheckpointIO
from .config_checks import ConfigError
from .configs import packaged_config
from .cpu_backend.cpu_memory import keep_freed_memory
from .data import HyKeyDataModule
from .models.spectral_input import needs_camera_frames
from .progress import to_terminal
from .training import CheckpointError, HyKeyLitModule, network_spec
from .training.callbacks import default_callbacks
from .training.log_progress import LogLines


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


PROFILES = {
    # one GPU or many: bf16 autocast (the losses stay float32, see HyKeyLitModule), cuDNN's autotuner for the
    # fixed 272x512 input, TF32 matrix products (the reference trains with matmul precision 'high' too)
    "gpu": {"precision": "bf16-mixed", "cudnn_benchmark": True, "matmul_precision": "high"},
}


def apply_profile(name: str | None, trainer_config: dict[str, Any]) -> None:
    """Apply a trainer profile: its precision where ``trainer.precision`` is not set, and the torch settings."""
    if name is None:
        return
    if name not in PROFILES:
        raise SystemExit(f"error: --profile {name!r}: the profiles are {sorted(PROFILES)}")
    profile = PROFILES[name]
    if trainer_config.get("precision") is None:
        trainer_config["precision"] = profile["precision"]
    torch.backends.cudnn.benchmark = profile["cudnn_benchmark"]
    torch.set_float32_matmul_precision(profile["matmul_precision"])


def holds_a_run(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds what a run writes: checkpoints, a CSV log or test metrics."""
    return (any((run_dir / "checkpoints").glob("*.ckpt")) or (run_dir / "csv" / "metrics.csv").exists()
            or (run_dir / "test_metrics.json").exists())


def _reads_camera_frames(kind: str) -> bool:
    try:
        return needs_camera_frames(kind)
    except ValueError:  # the module's own check names the key and the choices
        return False


def trainer_bar_wanted(trainer_config: dict[str, Any]) -> bool:
    """The trainer shows progress (Lightning's default) unless the config switches it off."""
    return trainer_config.get("enable_progress_bar") is not False


def run_folder(runs_dir: str | Path, run_name: str) -> Path:
    """``<runs_dir>/<run_name>``; a name that leaves ``runs_dir`` (``../x``, an absolute path) is refused: ``fit
    --overwrite`` deletes that folder."""
    runs, name = Path(runs_dir), str(run_name)
    folder = runs / name
    if not name or Path(name).is_absolute() or not folder.resolve().is_relative_to(runs.resolve()) \
            or folder.resolve() == runs.resolve():
        raise ConfigError(f"run_name: {name!r} is not a folder name inside runs_dir {runs_dir} (no '..', no "
                          "absolute path)")
    return folder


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
        if first_process and not cfg["ckpt_path"] and holds_a_run(run_dir):
            if not cfg["overwrite"]:
                raise SystemExit(f"error: {run_dir} holds an earlier run (checkpoints or logs): resume it with "
                                 "--ckpt_path last, choose another --run_name, or replace it with --overwrite true")
            print(f"--overwrite: removing the earlier run in {run_dir}")
            shutil.rmtree(run_dir)
        try:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / ".write_test").touch()
            (run_dir / ".write_test").unlink()
        except OSError as err:
            raise SystemExit(f"error: cannot write the run folder {run_dir}: {err.strerror or err}") from err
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
            ModelCheckpoint(dirpath=str(run_dir / "checkpoints"), monitor="val/score", mode="max",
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


def _table_value(key: str, value: float) -> str:
    """Every rate (a fraction in the files) in percent, counts as counts."""
    name = key.rsplit("/", 1)[-1]
    if name in ("pairs", "failures"):
        return f"{value:.0f}"
    if name == "matches_per_pair":
        return f"{value:.1f}"
    return f"{100 * value:.2f} %"


def _print_table(metrics: dict[str, float], path: Path, show: bool = True, caption: str = "") -> None:
    rows = [(k, _table_value(k, v)) for k, v in sorted(metrics.items())]
    width = max(len(k) for k, _ in rows) if rows else 10
    value_width = max([len("value"), *(len(v) for _, v in rows)])
    lines = [f"| {'metric'.ljust(width)} | {'value'.rjust(value_width)} |",
             f"|{'-' * (width + 2)}|{'-' * (value_width + 1)}:|"]
    lines += [f"| {k.ljust(width)} | {v.rjust(value_width)} |" for k, v in rows]
    table = "\n".join(lines) + (f"\n\n{caption}" if caption else "")
    if show:
        print(table)
    path.write_text(table + "\n")


@dataclass
class FitOutcome:
    """What one run produced: where it lives, its best checkpoint and score, its W&B run, its test metrics."""

    run_dir: Path
    config: dict[str, Any]
    best_checkpoint: str | None = None
    best_val_score: float | None = None
    wandb_run_id: str | None = None
    wandb_run_path: str | None = None
    test_results: dict[str, float] | None = None
    epochs_run: int = 0


def _with_default_config(argv: list[str]) -> list[str]:
    if not any(a == "--config" or a.startswith("--config=") for a in argv) and not any(
            a in ("-h", "--help") for a in argv):
        argv = ["--config", packaged_config("demo")] + argv
    return [packaged_config(a) if i > 0 and argv[i - 1] == "--config" else a for i, a in enumerate(argv)]


def _fit_or_interrupt(cli: HyKeyCLI, ckpt_path: str | None) -> None:
    """``trainer.fit``; Lightning answers Ctrl-C with ``sys.exit(1)`` and leaves SIGINT ignored: here the default
    handler comes back and a ``KeyboardInterrupt`` goes up, so that callers (a sweep worker) see an interrupt."""
    try:
        cli.trainer.fit(cli.model, datamodule=cli.datamodule, ckpt_path=ckpt_path, weights_only=True)
    except SystemExit:
        if cli.trainer.interrupted:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            raise KeyboardInterrupt("training interrupted") from None
        raise


def check_config(args: list[str] | dict[str, Any]) -> None:
    """Parse a run's config and build its model and data module without running anything; a bad key or value
    raises ``ConfigError`` with the message (nothing is written)."""
    cli_args = args if isinstance(args, dict) else _with_default_config(list(args))
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")
    try:
        HyKeyCLI(HyKeyLitModule, HyKeyDataModule, run=False, args=cli_args, check_only=True,
                 parser_kwargs={"prog": "python -m hykey_lit.fit", "exit_on_error": False})
    except ConfigError:
        raise
    except (ArgumentError, TypeError, ValueError) as err:
        raise ConfigError(" ".join(str(err).split())[:1000]) from err
    except SystemExit as err:  # jsonargparse printed the reason to stderr
        raise ConfigError(f"the config does not parse (exit {err.code}; the reason is printed above)") from err


def run_fit(args: list[str] | dict[str, Any], callbacks: list[Any] | None = None,
            announce: bool = True) -> FitOutcome:
    """One run: fit, then test the best checkpoint. ``args`` is a command line (the demo config is prepended
    when it names none) or a complete config as a dict (what the sweeps build). PyTorch's deterministic-algorithm
    setting (switched on for CPU runs) is the caller's again afterwards."""
    deterministic = torch.are_deterministic_algorithms_enabled(), \
        torch.is_deterministic_algorithms_warn_only_enabled()
    try:
        return _run_fit(args, callbacks, announce)
    finally:
        torch.use_deterministic_algorithms(deterministic[0], warn_only=deterministic[1])


def _run_fit(args: list[str] | dict[str, Any], callbacks: list[Any] | None, announce: bool) -> FitOutcome:
    if isinstance(args, dict):
        cli_args: list[str] | dict[str, Any] = args
    else:
        cli_args = _with_default_config(list(args))
    # the command line is passed on as ``args`` (with the default config prepended): that is intended here
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")
    try:
        cli = HyKeyCLI(HyKeyLitModule, HyKeyDataModule, run=False, args=cli_args,
                       save_config_kwargs={"overwrite": True}, extra_callbacks=callbacks,
                       parser_kwargs={"prog": "python -m hykey_lit.fit", "exit_on_error": False})
    except (ConfigError, CheckpointError) as err:  # a setting that cannot be meant, a bad model.init_from: one line
        raise SystemExit(f"error: {err}") from None
    except ArgumentError as err:  # an option or value the parser refuses: the reason alone, not the whole usage
        reason = " ".join(str(err).split())[:1000]
        raise SystemExit(f"error: {reason} (python -m hykey_lit.fit --help lists the options)") from None
    except MisconfigurationException as err:  # Lightning's own check of a trainer or callback setting
        raise SystemExit(f"error: {' '.join(str(err).split())}") from None
    run_dir = cli.run_dir
    config = json.loads(json.dumps(cli.config.as_dict(), default=str))
    outcome = FitOutcome(run_dir=run_dir, config=config)
    for logger in cli.trainer.loggers:
        if isinstance(logger, WandbLogger) and cli.trainer.is_global_zero:  # other DDP ranks hold a dummy run
            logger.experiment.config.update({"config": config, "git_commit": git_commit()}, allow_val_change=True)
            outcome.wandb_run_id = logger.experiment.id
    ckpt_path = cli.config["ckpt_path"]
    if ckpt_path == "last":
        ckpt_path = str(run_dir / "checkpoints" / "last.ckpt")
        if not Path(ckpt_path).exists():
            raise SystemExit(f"error: --ckpt_path last: no {ckpt_path} to resume from")
    if ckpt_path:
        try:  # one line for a truncated, foreign or other-network checkpoint, before Lightning reads it
            saved = HyKeyLitModule.from_checkpoint(ckpt_path).hparams["network_spec"]
        except CheckpointError as err:
            raise SystemExit(f"error: --ckpt_path: {err}") from None
        wanted = network_spec(cli.model.network)
        if json.dumps(saved, sort_keys=True, default=str) != json.dumps(wanted, sort_keys=True, default=str):
            raise SystemExit(f"error: --ckpt_path {ckpt_path}: its network {saved} is not this run's {wanted}; "
                             "resume with the run's own config, or start from its weights with --model.init_from")
    try:
        _fit_or_interrupt(cli, ckpt_path)
        outcome.epochs_run = cli.trainer.current_epoch
        callback = cli.trainer.checkpoint_callback
        if callback is not None and callback.best_model_path:
            outcome.best_checkpoint = callback.best_model_path
            score = callback.best_model_score
            outcome.best_val_score = float(score) if score is not None else None
        if cli.config["test"] and not cli.trainer.fast_dev_run:
            best = outcome.best_checkpoint
            if not best and cli.trainer.global_step == 0 and announce:
                print("notice: no training step ran (trainer.max_epochs 0?): the test below scores the initial, "
                      "untrained weights")
            # Lightning's own table repeats ours below: on a terminal only (a log keeps one)
            cli.trainer.test(cli.model, datamodule=cli.datamodule, ckpt_path=best, weights_only=True,
                             verbose=announce and to_terminal())
            results = getattr(cli.model, "test_results", None)
            if results:
                outcome.test_results = results
                (run_dir / "test_metrics.json").write_text(json.dumps(results, indent=1))
                if announce:
                    print(f"\ntest metrics of {best or 'the final weights'}:")
                estimator = cli.model.estimator
                _print_table(results, run_dir / "test_metrics.md", show=announce,
                             caption=f"pose by {estimator.name} at {estimator.threshold_px:g} px")
    finally:
        # a run that raised still closes its W&B run, so the next run (a sweep's next trial) starts clean
        for logger in cli.trainer.loggers:
            if isinstance(logger, WandbLogger):
                import wandb

                run_path = Path(wandb.run.dir).resolve().parent if wandb.run is not None else run_dir / "wandb"
                outcome.wandb_run_path = str(run_path)
                wandb.finish()
                if announce:
                    print(f"\nW&B run: {run_path}\n  upload it with: wandb sync {run_path}")
    if announce:
        print(f"run folder: {run_dir}")
    return outcome


def main(args: list[str] | None = None) -> dict[str, float] | None:
    """The command line entry point; returns the test metrics (None when not tested)."""
    return run_fit(list(sys.argv[1:] if args is None else args)).test_results


def cli() -> None:
    """``python -m hykey_lit.fit`` and ``hykey-fit``: ``main`` inside the error boundary (``hykey_lit.cli``)."""
    from .cli import run_command

    try:
        run_command(lambda: main() and None)
    except KeyboardInterrupt:
        print("\ninterrupted: resume with --ckpt_path last", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    cli()
