"""TPE seeded per trial: every worker of a study (processes on one machine, or many machines) draws other values.

A seeded ``TPESampler`` in each worker process draws the same random start-up values in each of them: two workers
started together ran the same trial twice. Seeding the draw of each trial by its number (unique in the storage)
keeps a one-worker search reproducible and makes parallel workers explore; TPE itself is stateless between
trials (it reads the study's history), so a fresh one per trial samples as one long-lived sampler would.
"""

from __future__ import annotations

from typing import Any

import optuna
from optuna.distributions import BaseDistribution
from optuna.trial import FrozenTrial, TrialState


class TrialSeededTPESampler(optuna.samplers.BaseSampler):
    def __init__(self, seed: int = 0, **tpe_options: Any) -> None:
        self.seed = seed
        self.tpe_options = tpe_options
        self._samplers: dict[int, optuna.samplers.TPESampler] = {}

    def _for(self, trial: FrozenTrial | optuna.Trial) -> optuna.samplers.TPESampler:
        if trial.number not in self._samplers:
            self._samplers[trial.number] = optuna.samplers.TPESampler(seed=self.seed + trial.number,
                                                                      **self.tpe_options)
        return self._samplers[trial.number]

    def infer_relative_search_space(self, study: optuna.Study, trial: FrozenTrial) -> dict[str, BaseDistribution]:
        return self._for(trial).infer_relative_search_space(study, trial)

    def sample_relative(self, study: optuna.Study, trial: FrozenTrial,
                        search_space: dict[str, BaseDistribution]) -> dict[str, Any]:
        return self._for(trial).sample_relative(study, trial, search_space)

    def sample_independent(self, study: optuna.Study, trial: FrozenTrial, param_name: str,
                           param_distribution: BaseDistribution) -> Any:
        return self._for(trial).sample_independent(study, trial, param_name, param_distribution)

    def before_trial(self, study: optuna.Study, trial: FrozenTrial) -> None:
        self._for(trial).before_trial(study, trial)

    def after_trial(self, study: optuna.Study, trial: FrozenTrial, state: TrialState,
                    values: list[float] | None) -> None:
        self._for(trial).after_trial(study, trial, state, values)
        self._samplers.pop(trial.number)
