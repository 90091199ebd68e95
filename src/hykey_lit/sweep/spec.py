"""A sweep file (``ablations/*.yaml``, ``sweeps/*.yaml``) read into a typed, validated :class:`SweepSpec`.

A sweep is data: a base config at a scale, overrides for every trial, and either a **grid** of named cells (the
paper's ablations; each cell is one trial) or a **search** space (TPE + pruning). Keys of overrides are dotted
config paths (``model.weights.epi``); see ``ablations/loss_terms.yaml`` for a commented example.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from ..metrics.names import CATALOGUE, REPORT_DEFAULT, logged_metrics
from .sweep_file import ReportMetricEntry, SweepSpecError, parse_sweep_file

SCALES = ("tiny", "demo", "paper")
REPORT_LAYOUTS = ("terms", "schedule", "params")


@dataclass(frozen=True)
class Cell:
    """One grid point: a name (its Optuna parameter value), overrides, and an optional second stage that
    fine-tunes from the first stage's best checkpoint (``then``: the two-stage recipe)."""

    name: str
    overrides: dict[str, Any]
    then: dict[str, Any] | None = None
    label: str | None = None
    base: str | None = None  # the grid cell this one replicates (None: itself)
    replicate: int = 0  # replicate k trains with seed_everything + 1000 k; replicate 0 is the cell itself

    @property
    def group(self) -> str:
        """The grid cell of the sweep file that this (replicate) cell belongs to."""
        return self.base or self.name

    def replicated(self, k: int) -> Cell:
        """Replicate ``k`` of this grid cell: itself for 0, else ``<name>.r<k>``."""
        return self if k == 0 else replace(self, name=f"{self.name}.r{k}", base=self.name, replicate=k)


@dataclass(frozen=True)
class Param:
    """One dimension of a search space: ``float`` (optionally ``log``), ``int`` or ``categorical``."""

    key: str
    kind: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    @property
    def stored_as_json(self) -> bool:
        """A categorical with a list or mapping among its choices (channel widths): Optuna stores scalar choices
        only, so every choice of it -- and every value queued for it -- is stored as its JSON."""
        return self.kind == "categorical" and any(isinstance(c, (list, dict)) for c in self.choices)


@dataclass(frozen=True)
class ReportMetric:
    label: str
    key: str
    scale: float = 1.0
    higher_is_better: bool = True


# Test metrics a sweep file's ``report.metrics`` can name by label (or give as {label, key, scale}): the
# registry's catalogue (``metrics/names.py``), as the runs log them in test.
METRIC_CATALOGUE = {label: ReportMetric(m.label, m.logged("test"), m.scale, m.higher_is_better)
                    for label, m in CATALOGUE.items()}
DEFAULT_REPORT_METRICS = tuple(METRIC_CATALOGUE[m.label] for m in REPORT_DEFAULT)


@dataclass(frozen=True)
class SweepSpec:
    path: Path
    name: str
    kind: str
    base: str  # the default scale (tiny, demo, paper) or a config file; ``--scale`` picks a packaged one instead
    metric: str
    direction: str
    storage: str
    runs_dir: str
    trials: int
    trial_minutes: float | None = None  # a search's time budget per trial: training stops there (trainer.max_time)
    fixed: dict[str, Any] = field(default_factory=dict)
    scales: dict[str, dict[str, Any]] = field(default_factory=dict)
    cells: tuple[Cell, ...] = ()
    params: tuple[Param, ...] = ()
    start_from: tuple[dict[str, Any], ...] = ()  # a search's first trials, queued as given (a known recipe)
    sampler_seed: int = 0
    sampler_startup_trials: int = 10  # TPE's random trials before it models the space (Optuna's default)
    pruner: dict[str, Any] | None = None
    heartbeat_interval: int = 30
    grace_period: int = 90
    max_retry: int = 2
    replicates: int = 1
    report_layout: str = "terms"
    report_metrics: tuple[ReportMetric, ...] = DEFAULT_REPORT_METRICS
    compare_to: str | None = None  # report: paired differences of every cell against this one

    @property
    def is_grid(self) -> bool:
        return bool(self.cells)

    def expanded(self, replicates: int | None = None, only: list[str] | None = None) -> SweepSpec:
        """The grid with ``replicates`` seeds per cell (replicate 0 keeps the cell's name, k >= 1 is
        ``<name>.r<k>``) and only the cells named in ``only`` (grid names, before replication)."""
        if not self.is_grid:
            if only:
                raise SweepSpecError(f"{self.path}: --cells needs a grid sweep file")
            return self
        base = [c for c in self.cells if c.replicate == 0]
        if only:
            unknown = sorted(set(only) - {c.name for c in base})
            if unknown:
                raise SweepSpecError(f"{self.path}: --cells {unknown}: no such grid cells; the cells are "
                                     f"{[c.name for c in base]}")
            base = [c for c in base if c.name in only]
        n = self.replicates if replicates is None else replicates
        if n < 1:
            raise SweepSpecError(f"{self.path}: replicates must be >= 1, got {n}")
        cells = [c.replicated(k) for c in base for k in range(n)]
        return replace(self, cells=tuple(cells), replicates=n, trials=len(cells))

    def cell(self, name: str) -> Cell:
        for c in self.cells:
            if c.name == name:
                return c
        raise KeyError(f"{self.path}: no grid cell named {name!r}")

    def resolve_cell(self, name: str) -> Cell:
        """The cell a queued trial names, also where this expansion leaves it out: replicate k of a grid cell
        (``<cell>.r<k>``) past this expansion's replicates, which another ``sweep run --replicates`` queued."""
        try:
            return self.cell(name)
        except KeyError:
            pass
        match = re.fullmatch(r"(.+)\.r([1-9][0-9]*)", name)
        if match:
            for c in self.cells:
                if c.name == match.group(1) and c.replicate == 0:
                    return c.replicated(int(match.group(2)))
        cells = sorted({c.group for c in self.cells})
        raise KeyError(f"{self.path}: the study queued cell {name!r}, which the file does not have (its cells: "
                       f"{', '.join(cells)})")


def scale_label(spec: SweepSpec, scale: str | None) -> str:
    """The scale a run stands for: ``--scale``, else the file's ``base``; ``custom`` for a base config file."""
    name = scale or spec.base
    return name if name in SCALES else "custom"


def _fail(path: Path, message: str) -> SweepSpecError:
    return SweepSpecError(f"{path}: {message}")


def _slug_ok(name: str) -> bool:
    return re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.+-]*", name) is not None


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep file; every problem is a :class:`SweepSpecError` naming the file and key. Types
    and unknown keys are the schema's (``sweep_file.SweepFile``, parsed by jsonargparse); the checks here are
    what a type cannot say."""
    path = Path(path)
    if not path.is_file():
        raise SweepSpecError(f"{path}: no such sweep file")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise _fail(path, f"not valid YAML: {err}") from err
    if not isinstance(raw, dict):
        raise _fail(path, "a sweep file is a mapping (name, base, metric, grid or search, ...)")
    for key in ("name", "base", "metric"):
        if not raw.get(key):
            raise _fail(path, f"'{key}' is required")
    f = parse_sweep_file(path, raw)
    if not _slug_ok(f.name):
        raise _fail(path, f"name {f.name!r}: use letters, digits, '_', '-', '.', '+' (it names folders and W&B groups)")
    if f.base not in SCALES and not (path.parent / f.base).is_file() and not Path(f.base).is_file():
        raise _fail(path, f"base {f.base!r}: one of {SCALES} (a packaged config) or a config file")
    if f.metric != "val/score" and not f.metric.startswith("test/"):
        raise _fail(path, f"metric {f.metric!r}: 'val/score' (best validation score) or a test metric 'test/...'")
    if f.metric != "val/score":
        _check_logged(path, "metric", f.metric)
    scales = {}
    for s, v in (f.scales or {}).items():
        if s not in SCALES:
            raise _fail(path, f"scales.{s}: not one of {SCALES}")
        if v is not None and not isinstance(v, dict):
            raise _fail(path, f"scales.{s}: a mapping of dotted config keys to values, not {type(v).__name__}")
        scales[s] = dict(v or {})

    if (f.grid is None) == (f.search is None):
        raise _fail(path, "give exactly one of 'grid' (named cells) or 'search' (a parameter space)")
    cells: list[Cell] = []
    if f.grid is not None:
        if not f.grid:
            raise _fail(path, "grid must be a non-empty list of cells {name, set, then}")
        for i, item in enumerate(f.grid):
            if not _slug_ok(item.name):
                raise _fail(path, f"grid[{i}].name {item.name!r}: use letters, digits, '_', '-', '.', '+'")
            cells.append(Cell(item.name, dict(item.set or {}), None if item.then is None else dict(item.then),
                              item.label))
        names = [c.name for c in cells]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise _fail(path, f"grid cell names must be unique; repeated: {dupes}")

    params: list[Param] = []
    if f.search is not None:
        if not f.search:
            raise _fail(path, "search must map dotted config keys to {type: float|int|categorical, ...}")
        for key, p in f.search.items():
            if p.type == "categorical":
                if not p.choices:
                    raise _fail(path, f"search.{key}: categorical needs a non-empty list of 'choices'")
                params.append(Param(key, "categorical", choices=tuple(p.choices)))
                continue
            if p.low is None or p.high is None:
                raise _fail(path, f"search.{key}: needs low and high")
            if not p.low < p.high:
                raise _fail(path, f"search.{key}: needs low < high, got {p.low:g} and {p.high:g}")
            params.append(Param(key, p.type, p.low, p.high, p.log))

    start_from = _start_from(path, f.start_from, params)
    trials = f.budget.trials if f.budget.trials is not None else len(cells) if cells else 20
    if trials < 1:
        raise _fail(path, "budget.trials must be >= 1")
    trial_minutes = f.budget.trial_minutes
    if trial_minutes is not None and not (math.isfinite(trial_minutes) and trial_minutes > 0):
        raise _fail(path, f"budget.trial_minutes must be > 0, got {trial_minutes:g}")
    if f.replicates < 1:
        raise _fail(path, f"replicates: must be >= 1, got {f.replicates}")
    interval, grace = f.heartbeat.interval, f.heartbeat.grace
    if interval < 1 or grace < 1 or f.max_retry < 0:
        raise _fail(path, "heartbeat.interval and heartbeat.grace must be >= 1 s, max_retry >= 0; got "
                          f"{interval}, {grace}, {f.max_retry}")
    layout = f.report.layout or ("terms" if cells else "params")
    compare_to = f.report.compare_to if f.report.compare_to is not None else f.compare_to
    if compare_to is not None and compare_to not in {c.name for c in cells}:
        raise _fail(path, f"compare_to {compare_to!r}: not a grid cell; the cells are {[c.name for c in cells]}")
    metrics = tuple(_report_metric(path, m) for m in f.report.metrics) or DEFAULT_REPORT_METRICS
    if f.sampler.n_startup_trials < 1:
        raise _fail(path, f"sampler.n_startup_trials must be >= 1, got {f.sampler.n_startup_trials}")
    pruner = None
    if f.pruner is not None:
        pruner = {k: v for k, v in dataclasses.asdict(f.pruner).items() if v is not None}
        for key in ("n_startup_trials", "n_warmup_steps"):
            if pruner.get(key, 0) < 0:
                raise _fail(path, f"pruner.{key} must be >= 0")
    return SweepSpec(
        path=path, name=f.name, kind=f.kind or ("grid" if cells else "search"), base=f.base,
        metric=f.metric, direction=f.direction, storage=f.storage or f"sqlite:///runs/sweeps/{f.name}.db",
        runs_dir=f.runs_dir, trials=trials, trial_minutes=trial_minutes, fixed=dict(f.fixed or {}), scales=scales,
        cells=tuple(cells), params=tuple(params), start_from=start_from, sampler_seed=f.sampler_seed,
        sampler_startup_trials=f.sampler.n_startup_trials, pruner=pruner, heartbeat_interval=interval,
        grace_period=grace, max_retry=f.max_retry, report_layout=layout, report_metrics=metrics, replicates=1,
        compare_to=compare_to,
    ).expanded(f.replicates, None)


def _start_from(path: Path, value: Any, params: list[Param]) -> tuple[dict[str, Any], ...]:
    """``start_from``: trials the search runs first, each a value for every searched key (inside its range)."""
    if value is None:
        return ()
    if not params:
        raise _fail(path, "start_from: only a search has trials to start from")
    if not isinstance(value, list):
        raise _fail(path, "start_from: a list of mappings, each a value for every key of 'search'")
    out = []
    keys = {p.key for p in params}
    for i, item in enumerate(value):
        given = set(item) if isinstance(item, dict) else set()
        if given != keys:
            raise _fail(path, f"start_from[{i}]: give a value for every key of 'search' (missing "
                              f"{sorted(keys - given)}, not searched {sorted(given - keys)})")
        for p in params:
            v = item[p.key]
            inside = v in p.choices if p.kind == "categorical" else (
                isinstance(v, (int, float)) and not isinstance(v, bool) and p.low <= v <= p.high)
            if not inside:
                where = f"one of {list(p.choices)}" if p.kind == "categorical" else f"in [{p.low:g}, {p.high:g}]"
                raise _fail(path, f"start_from[{i}].{p.key}: {v!r} is not {where}")
        out.append(dict(item))
    return tuple(out)


def logged_test_metrics() -> set[str]:
    """Every ``test/...`` key a run logs (``metrics/names.py``)."""
    return logged_metrics("test")


def _check_logged(path: Path, where: str, key: str) -> None:
    """A metric key must be one the runs log: found before any trial trains, not after."""
    known = logged_test_metrics()
    if key not in known:
        close = sorted(k for k in known if k.split("@")[0] == key.split("@")[0]) or sorted(known)[:6]
        raise _fail(path, f"{where}: no run logs {key!r}; close to it: {', '.join(close)}")


def _report_metric(path: Path, entry: str | ReportMetricEntry) -> ReportMetric:
    """A catalogue label (``mAA@10``) or a mapping {label, key, scale}."""
    if isinstance(entry, str):
        if entry not in METRIC_CATALOGUE:
            raise _fail(path, f"report.metrics: unknown metric {entry!r}; the catalogue has "
                              f"{sorted(METRIC_CATALOGUE)}, or give {{label: ..., key: test/..., scale: ...}}")
        return METRIC_CATALOGUE[entry]
    _check_logged(path, "report.metrics", entry.key)
    known = next((m for m in METRIC_CATALOGUE.values() if m.key == entry.key), None)  # its direction
    return ReportMetric(entry.label, entry.key, entry.scale, known.higher_is_better if known else True)


