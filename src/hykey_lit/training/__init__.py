"""Training: the LightningModule and its figures, and one run as a library call (``run_fit``, ``check_config``,
``FitOutcome``; ``run.py``), with its run folder, loggers, trainer profiles and LightningCLI."""

from ..checkpoints import CheckpointError, build_network, network_spec, read_checkpoint
from .module import HyKeyLitModule
from .run import FitOutcome, check_config, run_fit

__all__ = ["CheckpointError", "FitOutcome", "HyKeyLitModule", "build_network", "check_config", "network_spec",
           "read_checkpoint", "run_fit"]
