"""The comparison tables of ``evaluate``: the paper's Tables 2 and 3 layout (best bold, second underlined, ±
the 95% interval and leads only where a paired interval excludes zero) and the first row's paired differences."""

from __future__ import annotations

import math

from ..metrics.intervals import Interval, runs_difference, runs_interval
from ..metrics.names import COMPARE, MetricName
from ..metrics.table import Cell, Table, ranked_column
from .compare import PerPair

# the paper's Tables 2 and 3 and the localisation (metrics/names.py)
TABLE_COLUMNS = [(m.key, m.label) for m in COMPARE]


def _value(metrics: dict[str, float], metric: MetricName) -> float | None:
    """The table's number (a rate in %, an error in px), or None where the metric has no pairs (shown as "–",
    never ranked)."""
    value = metrics.get(metric.key)
    if value is None or not math.isfinite(value):
        return None
    return metric.scale * value


def format_table(rows: dict[str, dict[str, float]], markdown: bool = True,
                 pairs: dict[str, dict[str, list[PerPair]]] | None = None) -> str:
    """Rows of detectors in the layout of the paper's Tables 2 and 3; best bold, second underlined
    (``metrics.table``; ``markdown=False``: no marks).

    With ``pairs`` (per detector and column, the per-pair values) each number gets ± the half-width of its 95%
    interval, and a lead is bold / underlined only when its paired interval over the next detector excludes zero.
    """
    names = list(rows)
    columns = []
    for m in COMPARE:
        values = [_value(rows[n], m) for n in names]
        intervals = [runs_interval(pairs[n][m.key]) if pairs and pairs.get(n, {}).get(m.key) else None
                     for n in names]

        def lead(i: int, j: int, key: str = m.key) -> Interval | None:
            return runs_difference(pairs[names[i]][key], pairs[names[j]][key]) if pairs else None

        columns.append(ranked_column(values, intervals, lead if pairs else None, marks=markdown,
                                     higher_is_better=m.higher_is_better))
    body: list[list[Cell | str]] = [[name, *(column[i] for column in columns)] for i, name in enumerate(names)]
    return Table(["detector", *(m.label for m in COMPARE)], body).markdown()


def mean_overall(runs: list[dict[str, float]]) -> dict[str, float]:
    """A group's row: the mean over its runs of every metric all of them have."""
    keys = set.intersection(*(set(r) for r in runs))
    return {k: float(sum(r[k] for r in runs) / len(runs)) for k in sorted(keys)
            if all(isinstance(r[k], (int, float)) for r in runs)}


def differences_table(rows: dict[str, dict[str, float]], pairs: dict[str, dict[str, list[PerPair]]]) -> str:
    """The first row's paired difference against every other row, per column: estimate [95% interval]; "tie"
    where the interval holds zero."""
    first, *others = list(rows)
    body: list[list[Cell | str]] = []
    for other in others:
        diffs = [runs_difference(pairs[first][m.key], pairs[other][m.key]) for m in COMPARE]
        body.append([f"{first} − {other}", *("–" if d is None else d.as_difference() for d in diffs)])
    return Table(["", *(f"Δ{m.label}" for m in COMPARE)], body).markdown()
