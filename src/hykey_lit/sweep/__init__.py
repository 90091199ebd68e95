"""Sweeps: the paper's ablations and open searches as YAML files, run as Optuna studies.

``python -m hykey_lit.sweep run|status|report FILE``; see ``ablations/`` and ``sweeps/``.
"""

from .spec import SweepSpec, SweepSpecError, load_spec
from .study import enqueue_grid, open_study, study_name
from .worker import TrialRunner, work

__all__ = ["SweepSpec", "SweepSpecError", "TrialRunner", "enqueue_grid", "load_spec", "open_study", "study_name",
           "work"]
