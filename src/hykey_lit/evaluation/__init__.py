"""The evaluation benchmark of ``python -m hykey_lit.evaluate``."""

from .benchmark import EvalConfig, dataset_roots, evaluate, export_predictions
from .detectors import ClassicalDetector, LearnedDetector, make_detector

__all__ = ["ClassicalDetector", "EvalConfig", "LearnedDetector", "dataset_roots", "evaluate",
           "export_predictions", "make_detector"]
