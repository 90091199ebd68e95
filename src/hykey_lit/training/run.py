"""One training run as a library call: ``run_fit`` parses a command line or a config dict, fits, tests the best
checkpoint and returns a ``FitOutcome``; ``check_config`` parses and builds without running. Refusals are typed
(``ConfigError``, ``CheckpointError``, an ``OSError`` naming the file): the commands' boundary prints them."""

from __future__ import annotations

import json
import signal
import warnings
from argparse import ArgumentError
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from lightning.pytorch.loggers import WandbLogger

from ..checkpoints import CheckpointError, network_spec
from ..config_checks import ConfigError
from ..configs import packaged_config
from ..data import HyKeyDataModule
from ..progress import to_terminal
from .lightning_cli import HyKeyCLI
from .loggers import git_commit
from .module import HyKeyLitModule
from .test_table import write_test_table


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


def with_default_config(argv: list[str]) -> list[str]:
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
    cli_args = args if isinstance(args, dict) else with_default_config(list(args))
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
        cli_args = with_default_config(list(args))
    # the command line is passed on as ``args`` (with the default config prepended): that is intended here
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")
    try:
        cli = HyKeyCLI(HyKeyLitModule, HyKeyDataModule, run=False, args=cli_args,
                       save_config_kwargs={"overwrite": True}, extra_callbacks=callbacks,
                       parser_kwargs={"prog": "python -m hykey_lit.fit", "exit_on_error": False})
    except ArgumentError as err:  # an option or value the parser refuses: the reason alone, not the whole usage
        reason = " ".join(str(err).split())[:1000]
        raise ConfigError(f"{reason} (python -m hykey_lit.fit --help lists the options)") from None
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
            raise CheckpointError(f"--ckpt_path last: no {ckpt_path} to resume from")
    if ckpt_path:
        try:  # one line for a truncated, foreign or other-network checkpoint, before Lightning reads it
            saved = HyKeyLitModule.from_checkpoint(ckpt_path).hparams["network_spec"]
        except CheckpointError as err:
            raise CheckpointError(f"--ckpt_path: {err}") from None
        wanted = network_spec(cli.model.network)
        if json.dumps(saved, sort_keys=True, default=str) != json.dumps(wanted, sort_keys=True, default=str):
            raise CheckpointError(f"--ckpt_path {ckpt_path}: its network {saved} is not this run's {wanted}; "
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
                write_test_table(results, run_dir / "test_metrics.md", show=announce,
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
