"""The sweep file's schema as typed dataclasses, parsed by jsonargparse (the parser the fit config already uses):
an unknown key or a value of the wrong type is refused in one line that names the file and the key. What a type
cannot say (a name that names folders, low < high, a metric the runs log) is checked in ``spec.load_spec``.

The overrides (``fixed``, ``scales``, a cell's ``set`` / ``then``, ``start_from``, ``choices``) are bare ``dict``
and ``list``: jsonargparse passes those through as they are, where ``dict[str, Any]`` would import and call any
``{class_path: ...}`` among the values while parsing (tested: ``tests/test_sweep.py``). They are config values
for the trial's fit, not objects of the sweep."""

from __future__ import annotations

import copy
import dataclasses
import re
import typing
from argparse import ArgumentError
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from jsonargparse import ArgumentParser

from ..config_checks import ConfigError


class SweepSpecError(ConfigError):
    """A sweep file that cannot be run; the message names the file and the key."""


@dataclass
class GridCellEntry:
    name: str
    set: dict | None = None  # dotted config keys -> values
    then: dict | None = None  # a second stage fine-tuned from the first's best checkpoint
    label: str | None = None


@dataclass
class SearchParamEntry:
    type: Literal["float", "int", "categorical"]
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: list | None = None


@dataclass
class BudgetEntry:
    trials: int | None = None  # default: the grid's cells, a search's 20
    trial_minutes: float | None = None  # a search's time budget per trial


@dataclass
class HeartbeatEntry:
    interval: int = 30
    grace: int = 90


@dataclass
class SamplerEntry:
    n_startup_trials: int = 10  # TPE's random trials before it models the space (Optuna's default)


@dataclass
class PrunerEntry:
    type: Literal["median", "none"]
    n_startup_trials: int | None = None
    n_warmup_steps: int | None = None


@dataclass
class ReportMetricEntry:
    label: str
    key: str
    scale: float = 1.0


@dataclass
class ReportEntry:
    layout: Literal["terms", "schedule", "params"] | None = None
    metrics: list[str | ReportMetricEntry] = field(default_factory=list)  # catalogue labels or {label, key, scale}
    compare_to: str | None = None


@dataclass
class SweepFile:
    name: str
    base: str
    metric: str
    kind: str | None = None
    direction: Literal["maximize", "minimize"] = "maximize"
    storage: str | None = None
    runs_dir: str = "runs/sweeps"
    budget: BudgetEntry = field(default_factory=BudgetEntry)
    fixed: dict | None = None
    replicates: int = 1
    compare_to: str | None = None
    scales: dict | None = None  # scale -> overrides
    grid: list[GridCellEntry] | None = None
    search: dict[str, SearchParamEntry] | None = None
    start_from: list | None = None
    sampler_seed: int = 0
    sampler: SamplerEntry = field(default_factory=SamplerEntry)
    pruner: PrunerEntry | None = None
    heartbeat: HeartbeatEntry = field(default_factory=HeartbeatEntry)
    max_retry: int = 2
    report: ReportEntry = field(default_factory=ReportEntry)


def _parser(schema: type = SweepFile) -> ArgumentParser:
    parser = ArgumentParser(exit_on_error=False)
    parser.add_argument("--sweep", type=schema)
    return parser


def _check_entries(path: Path, raw: dict[str, Any]) -> None:
    """Each grid cell and search dimension on its own first, so that a refusal names its cell or key
    (jsonargparse names the list or the mapping only)."""
    entries = []
    if isinstance(raw.get("grid"), list):
        entries += [(f"grid[{i}]", item, GridCellEntry) for i, item in enumerate(raw["grid"])]
    if isinstance(raw.get("search"), dict):
        entries += [(f"search.{key}", item, SearchParamEntry) for key, item in raw["search"].items()]
    for where, item, schema in entries:
        if not isinstance(item, dict):
            raise SweepSpecError(f"{path}: {where}: a mapping is expected, got {item!r}")
        parser = _parser(schema)
        try:
            parser.parse_object({"sweep": copy.deepcopy(item)})
        except ArgumentError as err:
            inner, what = _describe(err, schema)
            raise SweepSpecError(f"{path}: {'.'.join(p for p in (where, inner) if p)}: {what}") from None


def _entry_at(key: str, schema: type = SweepFile) -> type | None:
    """The dataclass of a (dotted) key of the file, for the known keys of a refusal."""
    node: Any = schema
    for part in [p for p in key.split(".") if p]:
        if not dataclasses.is_dataclass(node):
            return None
        hints = typing.get_type_hints(node)
        if part not in hints:
            return None
        node = _dataclass_in(hints[part])
    return node if dataclasses.is_dataclass(node) else None


def _dataclass_in(hint: Any) -> Any:
    """The dataclass a type holds (itself, in an Optional, a list or a dict's values), else the type."""
    if dataclasses.is_dataclass(hint):
        return hint
    for arg in typing.get_args(hint):
        found = _dataclass_in(arg)
        if dataclasses.is_dataclass(found):
            return found
    return hint


def _expected(text: str) -> str:
    """What jsonargparse says it expected, NoneType left out (every optional key may be left out)."""
    literal = re.search(r"Expected an? typing\.Literal\[([^\]]*)\]", text)
    if literal:
        return f"one of {literal[1]}"
    names = sorted({n for n in re.findall(r"Expected an? <class '([^']+)'>", text) if n != "NoneType"})
    return " or ".join(names) if names else "another value"


def _describe(err: Exception, schema: type = SweepFile) -> tuple[str, str]:
    """jsonargparse's (several-line, nested) message as (the key, what is wrong with the value given)."""
    text = str(err)
    keys = [k.removeprefix("sweep").lstrip(".") for k in re.findall(r'[Kk]ey "([^"]*)"', text)]
    where = ".".join(k for k in keys if k)
    required = re.search(r"the following arguments are required: ([\w.]+)", text)
    if required:
        return where, f"'{required[1].removeprefix('sweep.')}' is required"
    unknown = re.findall(r"does not accept (?:nested key|option) '([^']+)'|Option '([^']+)' is not accepted", text)
    names = sorted({a or b for a, b in unknown})
    if names:
        group = re.search(r"Group 'sweep\.?([^']*)'", text)  # the innermost group jsonargparse names
        where = group[1] if group else where
        if len(names) == 1 and "." in names[0]:  # a nested key under a group of the file (budget.tirals)
            head, _, last = names[0].rpartition(".")
            where, names = ".".join(p for p in (where, head) if p), [last]
        entry = _entry_at(where, schema)
        known = f"; known: {sorted(f.name for f in dataclasses.fields(entry))}" if entry else ""
        return where, f"unknown keys {names}{known}"
    given = re.search(r"(?:Given value|Got value): (.*)", text)
    value = f", got {given[1].strip()[:80]}" if given else ""
    return where, f"expected {_expected(text)}{value}"


def parse_sweep_file(path: Path, raw: dict[str, Any]) -> SweepFile:
    """The file's mapping as a :class:`SweepFile`, or one :class:`SweepSpecError` naming the key."""
    hints = typing.get_type_hints(SweepFile)
    for f in dataclasses.fields(SweepFile):  # a group given as a scalar fails inside jsonargparse's instantiation
        group = [a for a in (typing.get_args(hints[f.name]) or (hints[f.name],)) if a is not type(None)]
        if len(group) == 1 and dataclasses.is_dataclass(group[0]) and raw.get(f.name) is not None and \
                not isinstance(raw[f.name], dict):
            raise SweepSpecError(f"{path}: {f.name}: a mapping is expected (e.g. {f.name}: {{...: ...}}), got "
                                 f"{raw[f.name]!r}")
    _check_entries(path, raw)
    parser = _parser()
    try:  # parse_object rewrites what it is given: a copy
        return parser.instantiate(parser.parse_object({"sweep": copy.deepcopy(raw)})).sweep
    except ArgumentError as err:
        where, what = _describe(err)
        raise SweepSpecError(f"{path}: {where + ': ' if where else ''}{what}") from None
