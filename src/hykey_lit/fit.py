"""``python -m hykey_lit.fit``: the training command (``hykey_lit.commands.fit``); the run is the library's
``hykey_lit.training.run_fit``, also importable here."""

from .commands.fit import cli, main
from .training.run import FitOutcome, check_config, run_fit

__all__ = ["FitOutcome", "check_config", "cli", "main", "run_fit"]

if __name__ == "__main__":
    cli()
