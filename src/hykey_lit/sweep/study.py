"""Optuna storage and study for a sweep: one study per (sweep file, scale), created before any worker starts.

Storage is an :class:`optuna.storages.RDBStorage` (SQLite by default, PostgreSQL for many machines) with
heartbeats: a trial whose worker died (killed, preempted, machine lost) goes stale after ``grace`` seconds, is
marked failed and re-queued with the same parameters by ``RetryHeartbeatStaleTrialCallback``; its retry resumes
from the run folder's ``last.ckpt``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import optuna
import sqlalchemy
import sqlalchemy.exc
from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from .sampler import TrialSeededTPESampler
from .spec import SweepSpec, SweepSpecError, scale_label

# heartbeats and their retry callback are marked experimental in Optuna; they are what multi-machine sweeps need
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)

# a trial set these user attributes when it stopped without finishing: it is run again on the next `sweep run`
INTERRUPTED = "interrupted"
ERROR = "error"


def study_name(spec: SweepSpec, scale: str | None) -> str:
    """``loss_terms-demo``: results of different scales never mix in one study."""
    return f"{spec.name}-{scale_label(spec, scale)}"


def serialise_sqlite_transactions(engine: sqlalchemy.engine.Engine) -> None:
    """Make every transaction on a SQLite engine take the database's write lock when it begins.

    Optuna claims a queued trial by reading it ``FOR UPDATE`` and setting it RUNNING only if it is still WAITING.
    SQLite ignores ``FOR UPDATE``, and Python's sqlite3 opens a transaction only at the first write, so two workers
    could both read WAITING and both run the same trial (one then fails with "Cannot tell a COMPLETE trial").
    ``BEGIN IMMEDIATE`` turns that read-check-write into one locked step; the others wait (``timeout``) for it.
    This is SQLAlchemy's documented pysqlite recipe (driver transactions off, SQLAlchemy emits BEGIN).
    """

    @sqlalchemy.event.listens_for(engine, "connect")
    def _driver_transactions_off(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None

    @sqlalchemy.event.listens_for(engine, "begin")
    def _begin_immediate(connection: sqlalchemy.engine.Connection) -> None:
        connection.exec_driver_sql("BEGIN IMMEDIATE")

    engine.dispose()  # connections opened before the listeners (schema set-up) leave the pool


def make_storage(spec: SweepSpec, url: str | None = None, read_only: bool = False) -> RDBStorage:
    """The study's storage; ``read_only`` (``status``, ``report``) takes no write lock, so that a study on a
    read-only disk or a database the user may only read can still be reported."""
    url = url or spec.storage
    engine_kwargs: dict[str, Any] = {}
    sqlite = url.startswith("sqlite:///")
    if sqlite:
        path = Path(url[len("sqlite:///"):])
        if not read_only:
            path.parent.mkdir(parents=True, exist_ok=True)
        # several local workers write to one file: wait for the lock instead of failing at once
        engine_kwargs["connect_args"] = {"timeout": 120}
    else:
        # a database server may drop idle connections during long trials; its FOR UPDATE locks claimed trials
        engine_kwargs["pool_pre_ping"] = True
    try:
        storage = RDBStorage(url, engine_kwargs=engine_kwargs, heartbeat_interval=spec.heartbeat_interval,
                             grace_period=spec.grace_period,
                             heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=spec.max_retry))
    except ImportError as err:  # SQLAlchemy imports the URL's database driver only now
        raise SweepSpecError(f"{url}: the database driver{' ' + err.name if err.name else ''} is not installed: "
                             f"{_driver_hint(url)}") from None
    if sqlite and not read_only:
        serialise_sqlite_transactions(storage.engine)
    return storage


def _driver_hint(url: str) -> str:
    scheme = url.split("://", 1)[0]
    if scheme.startswith("postgresql"):
        return ('pip install -e ".[postgres]" installs psycopg, the driver of postgresql+psycopg:// URLs (a bare '
                "postgresql:// asks SQLAlchemy for psycopg2)")
    return f"install the driver SQLAlchemy names for {scheme}:// (its dialects' documentation)"


def _pruner(spec: SweepSpec) -> optuna.pruners.BasePruner:
    if not spec.pruner or spec.pruner.get("type") == "none":
        return optuna.pruners.NopPruner()
    return optuna.pruners.MedianPruner(n_startup_trials=int(spec.pruner.get("n_startup_trials", 3)),
                                       n_warmup_steps=int(spec.pruner.get("n_warmup_steps", 1)))


def _storage_refusal(url: str, err: Exception, read_only: bool) -> SweepSpecError:
    cause = err.__cause__ or err.__context__ or err
    need = "readable" if read_only else "writable"
    return SweepSpecError(f"{url}: the study's storage cannot be used ({' '.join(str(cause).split())[:200]}); "
                          f"check that the file is a study database and {need}, or that the server is reachable")


def read_study(spec: SweepSpec, scale: str | None = None, storage: str | None = None) -> optuna.Study:
    """Load the study to read it (``status``, ``report``): nothing is written, so a read-only database serves;
    a study that is not there yet is created as ``open_study`` would. Its stored trials are checked as data
    (``check_stored``) before anything reads them."""
    url = storage or spec.storage
    try:
        study = optuna.load_study(study_name=study_name(spec, scale), storage=make_storage(spec, storage, True))
    except KeyError:
        return open_study(spec, scale, storage)
    except (optuna.exceptions.StorageInternalError, sqlalchemy.exc.SQLAlchemyError) as err:
        raise _storage_refusal(url, err, read_only=True) from err
    check_stored(study, url)
    return study


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _optional(kind: Any) -> Any:
    return lambda v: v is None or kind(v)


def _of(kind: type) -> Any:
    return lambda v: isinstance(v, kind) and not (kind is int and isinstance(v, bool))


# What this project stores on a trial and reads back, and the shape each must have: a study database may come
# from anyone, so a value of another type is refused once here instead of failing wherever it is read.
_USER_ATTRS: dict[str, Any] = {
    "run_name": _of(str), ERROR: _of(str), "skipped": _of(str), "duplicate_of": _of(int), "epochs": _of(int),
    "test": lambda v: isinstance(v, dict) and all(isinstance(k, str) and (_number(x) or x is None)
                                                  for k, x in v.items()),
    "best_val_score": _optional(_number), "fit_seconds": _number, "best_checkpoint": _optional(_of(str)),
    "run_dir": _of(str), "wandb_run_id": _optional(_of(str)), "wandb_run_path": _optional(_of(str)),
    "config": _of(dict), INTERRUPTED: _of(bool),
}
_SYSTEM_ATTRS: dict[str, Any] = {"fixed_params": _of(dict), "failed_trial": _of(int)}
_STUDY_ATTRS: dict[str, Any] = {"scale": _of(str), "sweep_file": _of(str), "kind": _of(str),
                                "cells": lambda v: isinstance(v, list) and all(isinstance(c, str) for c in v)}


def check_stored(study: optuna.Study, url: str) -> None:
    """Read every trial of ``study`` once and check what this project reads of it; a record Optuna cannot
    decode or an attribute of the wrong type is one ``SweepSpecError`` naming the storage and the record."""
    def bad(what: str) -> SweepSpecError:
        return SweepSpecError(f"{url}: {what}: the study's stored data is malformed (not written by a sweep)")

    try:
        trials = study.get_trials(deepcopy=False)
        study_attrs = study.user_attrs
    except (LookupError, ValueError, TypeError, AttributeError, json.JSONDecodeError) as err:
        raise bad(f"a record Optuna cannot decode ({type(err).__name__}: {' '.join(str(err).split())[:120]})"
                  ) from None
    for key, valid in _STUDY_ATTRS.items():
        if key in study_attrs and not valid(study_attrs[key]):
            raise bad(f"the study's attribute {key!r} is {study_attrs[key]!r:.60}")
    for t in trials:
        for attrs, checks, kind in ((t.user_attrs, _USER_ATTRS, "user"), (t.system_attrs, _SYSTEM_ATTRS, "system")):
            for key, valid in checks.items():
                if key in attrs and not valid(attrs[key]):
                    raise bad(f"trial {t.number}'s {kind} attribute {key!r} is {attrs[key]!r:.60}")
        cell = cell_of(t)
        if cell is not None and not isinstance(cell, str):
            raise bad(f"trial {t.number}'s cell is {cell!r:.60}")
        if t.value is not None and not _number(t.value):
            raise bad(f"trial {t.number}'s value is {t.value!r:.60}")


def open_study(spec: SweepSpec, scale: str | None = None, storage: str | None = None) -> optuna.Study:
    """Create (or load) the study. Grid sweeps use their cells as a categorical ``cell`` parameter."""
    name = study_name(spec, scale)
    url = storage or spec.storage
    try:
        sampler = TrialSeededTPESampler(spec.sampler_seed, n_startup_trials=spec.sampler_startup_trials)
        study = optuna.create_study(study_name=name, storage=make_storage(spec, storage), direction=spec.direction,
                                    sampler=sampler, pruner=_pruner(spec), load_if_exists=True)
    except (optuna.exceptions.StorageInternalError, sqlalchemy.exc.SQLAlchemyError) as err:
        raise _storage_refusal(url, err, read_only=False) from err
    check_stored(study, url)
    if "sweep_file" not in study.user_attrs:
        study.set_user_attr("sweep_file", str(spec.path))
        study.set_user_attr("kind", spec.kind)
        study.set_user_attr("scale", scale or spec.base)
        study.set_user_attr("cells", [c.name for c in spec.cells])
    return study


def cell_of(trial: optuna.trial.FrozenTrial) -> str | None:
    params = trial.system_attrs.get("fixed_params") or trial.params
    return params.get("cell")


def encode_params(spec: SweepSpec, values: dict[str, Any]) -> dict[str, Any]:
    """Values of the search's keys as Optuna stores them: the JSON of a value of a categorical stored as JSON
    (``Param.stored_as_json``; the worker's suggestion decodes it)."""
    return {p.key: json.dumps(values[p.key]) if p.stored_as_json else values[p.key] for p in spec.params}


def enqueue_start(study: optuna.Study, spec: SweepSpec) -> int:
    """Queue a search's ``start_from`` trials once (a rerun or a second worker queues nothing again)."""
    queued = 0
    for values in spec.start_from:
        before = len(study.get_trials(deepcopy=False))
        study.enqueue_trial(encode_params(spec, values), user_attrs={"start_from": True}, skip_if_exists=True)
        queued += len(study.get_trials(deepcopy=False)) > before
    return queued


def enqueue_grid(study: optuna.Study, spec: SweepSpec, retry_failed: bool = False) -> list[str]:
    """Queue every cell once. ``skip_if_exists`` keeps a cell that is already queued, running or finished from
    being queued again; a cell whose last trial was interrupted (Ctrl-C) -- or failed, with ``retry_failed`` --
    is queued again. Returns the names queued now."""
    queued = []
    trials = study.get_trials(deepcopy=False)
    by_cell: dict[str, list[optuna.trial.FrozenTrial]] = {}
    for t in trials:
        cell = cell_of(t)
        if cell is not None:
            by_cell.setdefault(cell, []).append(t)
    for cell in spec.cells:
        history = by_cell.get(cell.name, [])
        if not history:
            study.enqueue_trial({"cell": cell.name}, skip_if_exists=True)
            queued.append(cell.name)
            continue
        if any(t.state != TrialState.FAIL for t in history):
            continue  # waiting, running, complete or pruned: nothing to do
        last = max(history, key=lambda t: t.number)
        if last.user_attrs.get(INTERRUPTED) or retry_failed:
            study.enqueue_trial({"cell": cell.name}, user_attrs={"requeued_after": last.number})
            queued.append(cell.name)
    return queued


def trials_by_state(study: optuna.Study) -> dict[str, int]:
    counts: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        counts[t.state.name] = counts.get(t.state.name, 0) + 1
    return counts
