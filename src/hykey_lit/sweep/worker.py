"""A sweep worker: take queued trials from the study until none is left (grid) or the budget is spent (search).

One Optuna trial = one ``run_fit`` call on a config dict (two for a two-stage cell) = one W&B run, closed in a
``finally`` so a crashed trial never leaks into the next. Each trial's run folder is
``<runs_dir>/<study>/<cell or trial-NNN>/``; a retried trial reuses the folder of the trial it retries and
resumes from its ``last.ckpt``; a finished stage leaves ``outcome.json`` and is not run again.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import TrialState

from ..training.run import FitOutcome, run_fit
from .pruning import OptunaPruning
from .spec import SweepSpec, load_spec
from .study import ERROR, INTERRUPTED, cell_of, open_study, trials_by_state
from .trial_config import trial_config

OUTCOME_FILE = "outcome.json"
# a DDP trial's config file is read by its ranks only with this digest of it in their environment (ddp_trial.py)
DIGEST_VARIABLE = "HYKEY_TRIAL_CONFIG_SHA256"


def config_digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def uses_ddp(config: dict[str, Any]) -> bool:
    trainer = config.get("trainer") or {}
    devices, strategy = trainer.get("devices", 1), str(trainer.get("strategy") or "")
    many = (isinstance(devices, int) and (devices > 1 or devices == -1)) or (
        isinstance(devices, (list, tuple)) and len(devices) > 1) or (isinstance(devices, str) and "," in devices)
    return many or "ddp" in strategy


def outcome_record(outcome: FitOutcome) -> dict[str, Any]:
    """What a finished run leaves for its trial (``outcome.json``)."""
    return {"run_dir": str(outcome.run_dir), "best_checkpoint": outcome.best_checkpoint,
            "best_val_score": outcome.best_val_score, "wandb_run_id": outcome.wandb_run_id,
            "wandb_run_path": outcome.wandb_run_path, "epochs": outcome.epochs_run,
            "test": outcome.test_results or {}}


def _frozen(trial: optuna.Trial) -> optuna.trial.FrozenTrial:
    """The stored view of a running trial (its system attributes: queued parameters, retry of which trial)."""
    return next(t for t in trial.study.get_trials(deepcopy=False) if t.number == trial.number)


class TrialRunner:
    """The Optuna objective of a sweep."""

    def __init__(self, spec: SweepSpec, study_name: str, scale: str | None = None,
                 sets: dict[str, Any] | None = None) -> None:
        self.spec, self.study_name, self.scale, self.sets = spec, study_name, scale, dict(sets or {})
        self.root = Path(spec.runs_dir) / study_name
        self._seed_offset = 0  # set per grid trial: 1000 x its replicate index

    # -- what to run -------------------------------------------------------------------------------------
    def _stages(self, trial: optuna.Trial) -> tuple[str, list[tuple[str, dict[str, Any]]]]:
        spec = self.spec
        if spec.is_grid:
            # The queued cell is read, not suggested: a categorical's choices must be the same in every run of
            # a study, and --replicates / --cells change the list (Optuna refuses "dynamic value space"), so a
            # study first run with one replicate could not take more.
            queued = (_frozen(trial).system_attrs.get("fixed_params") or {}).get("cell")
            if queued is None:
                queued = trial.suggest_categorical("cell", [c.name for c in spec.cells])
            try:
                cell = spec.resolve_cell(queued)
            except KeyError:
                # Optuna hands a worker any queued trial: one of a cell its own --cells left out, or of a cell
                # added to the file after it started. The file is the grid's source of truth: read it again.
                cell = load_spec(spec.path).resolve_cell(queued)
            self._seed_offset = 1000 * cell.replicate  # a replicate trains with another seed, on the same data
            if cell.then is None:
                return cell.name, [(cell.name, dict(cell.overrides))]
            return cell.name, [(f"{cell.name}.stage1", dict(cell.overrides)),
                               (cell.name, {**cell.overrides, **cell.then})]
        values: dict[str, Any] = {}
        for p in spec.params:
            if p.stored_as_json:
                values[p.key] = json.loads(trial.suggest_categorical(p.key, [json.dumps(c) for c in p.choices]))
            elif p.kind == "categorical":
                values[p.key] = trial.suggest_categorical(p.key, list(p.choices))
            elif p.kind == "int":
                values[p.key] = trial.suggest_int(p.key, int(p.low), int(p.high), log=p.log)
            else:
                values[p.key] = trial.suggest_float(p.key, float(p.low), float(p.high), log=p.log)
        original = _frozen(trial).system_attrs.get("failed_trial", trial.number)  # a retry reuses the original's folder
        name = f"trial-{original:03d}"
        return name, [(name, values)]

    def _refuse_duplicates(self, trial: optuna.Trial, cell: str) -> None:
        """A grid trial runs only a queued cell that no other trial is running or has finished."""
        system_attrs = _frozen(trial).system_attrs
        if "fixed_params" not in system_attrs and "failed_trial" not in system_attrs:
            trial.set_user_attr("skipped", "no queued cell left (another worker took the last one)")
            raise optuna.TrialPruned("no queued grid cell left")
        others = trial.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))
        for other in others:
            if other.number != trial.number and cell_of(other) == cell:
                trial.set_user_attr("duplicate_of", other.number)
                raise optuna.TrialPruned(f"cell {cell} is already trial {other.number}")

    # -- running -----------------------------------------------------------------------------------------
    def _stage_config(self, trial: optuna.Trial, run_name: str, overrides: dict[str, Any]) -> dict[str, Any]:
        config = trial_config(self.spec, self.scale, overrides, self.sets)
        if self._seed_offset:
            config["seed_everything"] = int(config.get("seed_everything") or 0) + self._seed_offset
        config["run_name"] = run_name
        config["runs_dir"] = str(self.root)
        wandb = dict(config.get("wandb") or {})
        wandb.update(group=self.study_name, name=f"{self.study_name}-t{trial.number:03d}-{run_name}",
                     job_type=self.spec.kind, tags=sorted({*wandb.get("tags", []), self.study_name, self.spec.kind}))
        config["wandb"] = wandb
        if (self.root / run_name / "checkpoints" / "last.ckpt").exists():
            config["ckpt_path"] = "last"  # an interrupted earlier attempt: continue it
        else:
            config["overwrite"] = True  # an attempt that died before its first checkpoint: start it afresh
        return config

    def _run_stage(self, trial: optuna.Trial, config: dict[str, Any], prune: bool) -> dict[str, Any]:
        done = self.root / config["run_name"] / OUTCOME_FILE
        if done.exists():
            return json.loads(done.read_text())
        if config.get("ckpt_path") == "last":
            trial.set_user_attr("resumed_from", str(self.root / config["run_name"] / "checkpoints" / "last.ckpt"))
        callbacks = [OptunaPruning(trial, "val/score")] if prune else []
        if uses_ddp(config):
            return self._run_ddp_stage(config, done)
        started = time.perf_counter()
        outcome: FitOutcome = run_fit(config, callbacks=callbacks, announce=False)
        record = {**outcome_record(outcome), "fit_seconds": round(time.perf_counter() - started, 1)}
        done.write_text(json.dumps(record, indent=1))
        return record

    def _run_ddp_stage(self, config: dict[str, Any], done: Path) -> dict[str, Any]:
        """A multi-device trial runs in its own process: Lightning's DDP launcher re-runs that process's command
        once per extra device, and the process group dies with it instead of outliving the trial in the worker.
        (No pruning inside such a trial.)"""
        handoff = done.parent / "trial_config.json"
        handoff.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(config)
        handoff.write_text(text)
        result = subprocess.run([sys.executable, "-m", "hykey_lit.sweep.ddp_trial", str(handoff), str(done)],
                                env={**os.environ, DIGEST_VARIABLE: config_digest(text)})
        if result.returncode != 0 or not done.exists():
            raise RuntimeError(f"the DDP trial process exited with code {result.returncode}; its log is above")
        return json.loads(done.read_text())

    def __call__(self, trial: optuna.Trial) -> float:
        try:
            name, stages = self._stages(trial)
            if self.spec.is_grid:
                self._refuse_duplicates(trial, name)
            trial.set_user_attr("run_name", name)
            trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
            record: dict[str, Any] = {}
            init_from: str | None = None
            for i, (run_name, overrides) in enumerate(stages):
                if init_from is not None:
                    overrides = {**overrides, "model.init_from": init_from}
                config = self._stage_config(trial, run_name, overrides)
                last = i == len(stages) - 1
                trial.set_user_attr("config" if last else f"config.stage{i + 1}", config)
                record = self._run_stage(trial, config, prune=last and bool(self.spec.pruner))
                if not last:
                    if not record["best_checkpoint"]:
                        raise RuntimeError(f"{run_name}: stage {i + 1} left no checkpoint to fine-tune from")
                    init_from = record["best_checkpoint"]
                    trial.set_user_attr(f"stage{i + 1}_checkpoint", init_from)
            for key in ("run_dir", "best_checkpoint", "best_val_score", "wandb_run_id", "wandb_run_path", "epochs",
                        "fit_seconds"):
                if key in record:  # fit_seconds: not in the outcome of a DDP trial
                    trial.set_user_attr(key, record[key])
            trial.set_user_attr("test", record["test"])
            return self._objective(record)
        except optuna.TrialPruned:
            raise
        except KeyboardInterrupt:
            trial.set_user_attr(INTERRUPTED, True)
            raise
        except SystemExit as err:  # a parse error of the trial's config (jsonargparse exits): a failed trial
            message = f"the trial's config was refused (exit {err.code}): {err}"
            trial.set_user_attr(ERROR, message[:2000])
            raise RuntimeError(message) from None
        except Exception as err:
            # the message in the study (sweep status shows it), the traceback in the worker's log
            trial.set_user_attr(ERROR, f"{type(err).__name__}: {err}"[:2000])
            traceback.print_exc()
            raise

    def _objective(self, record: dict[str, Any]) -> float:
        metric = self.spec.metric
        value = record["best_val_score"] if metric == "val/score" else record["test"].get(metric)
        if value is None:
            raise RuntimeError(f"the run reported no {metric} (was it tested? is the metric name right?)")
        return float(value)


def work(spec: SweepSpec, scale: str | None = None, storage: str | None = None, sets: dict[str, Any] | None = None,
         max_trials: int | None = None, log: Any = print) -> int:
    """Run trials until the grid is done or the budget is spent; returns the number of trials this worker ran.

    With no queued trial but trials still running, the worker waits one grace period: a trial whose worker died
    goes stale, is re-queued by the heartbeat callback and taken here; live trials keep beating and it leaves.
    """
    study = open_study(spec, scale, storage)
    runner = TrialRunner(spec, study.study_name, scale, sets)
    threads = os.environ.get("HYKEY_SWEEP_THREADS")
    if threads:
        import torch

        torch.set_num_threads(int(threads))
    ran, deadline = 0, None
    finished: list[optuna.trial.FrozenTrial] = []
    while max_trials is None or ran < max_trials:
        optuna.storages.fail_stale_trials(study)
        states = trials_by_state(study)
        waiting, running = states.get("WAITING", 0), states.get("RUNNING", 0)
        if not waiting:
            budget_left = not spec.is_grid and sum(states.values()) < spec.trials
            if not budget_left:
                if running:
                    deadline = deadline or time.monotonic() + spec.grace_period + spec.heartbeat_interval
                    if time.monotonic() < deadline:
                        time.sleep(min(spec.heartbeat_interval, 5))
                        continue
                break
        deadline = None
        study.optimize(runner, n_trials=1, catch=(Exception,), gc_after_trial=True,
                       callbacks=[lambda _, t: finished.append(t)])
        ran += 1
        last = finished[-1]
        log(f"[{study.study_name}] trial {last.number} ({last.user_attrs.get('run_name', '?')}): {last.state.name}"
            + (f" value={last.value:.4f}" if last.value is not None else "")
            + (f" error={last.user_attrs[ERROR]}" if ERROR in last.user_attrs else ""))
    return ran
