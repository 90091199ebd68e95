"""The search's sampler: parallel workers of one study draw different trials; one worker is reproducible."""

from __future__ import annotations

from pathlib import Path

import optuna

from hykey_lit.sweep.sampler import TrialSeededTPESampler

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _ask(study: optuna.Study) -> dict[str, float]:
    trial = study.ask()
    return {"x": trial.suggest_float("x", 0, 1), "c": trial.suggest_categorical("c", ["a", "b", "c"])}


def test_two_workers_on_one_storage_draw_different_trials(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 's.db'}"
    optuna.create_study(study_name="s", storage=storage)

    def worker(sampler: optuna.samplers.BaseSampler) -> optuna.Study:  # a worker process: its own sampler
        return optuna.load_study(study_name="s", storage=storage, sampler=sampler)

    plain = [worker(optuna.samplers.TPESampler(seed=0)) for _ in range(2)]
    assert _ask(plain[0]) == _ask(plain[1])  # the defect: seeded samplers in two workers agree
    seeded = [worker(TrialSeededTPESampler(0)) for _ in range(2)]
    draws = [_ask(seeded[0]), _ask(seeded[1]), _ask(seeded[0]), _ask(seeded[1])]
    assert len({d["x"] for d in draws}) == 4


def test_one_worker_search_is_reproducible_and_uses_tpe_after_its_start() -> None:
    def search() -> list[float]:
        study = optuna.create_study(sampler=TrialSeededTPESampler(3, n_startup_trials=4))
        study.optimize(lambda t: (t.suggest_float("x", 0, 1) - 0.8) ** 2, n_trials=24)
        return [t.params["x"] for t in study.trials]

    first = search()
    assert first == search()
    # TPE models the objective after the start-up trials: its draws gather near the optimum 0.8
    start = sum(abs(x - 0.8) for x in first[:4]) / 4
    later = sum(abs(x - 0.8) for x in first[-8:]) / 8
    assert later < 0.5 * start
