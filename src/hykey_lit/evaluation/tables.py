"""The comparison tables of ``evaluate``: the paper's Tables 2 and 3 layout (best bold, second underlined, ±
the 95% interval and leads only where a paired interval excludes zero) and the first row's paired differences."""

from __future__ import annotations

import math

from ..metrics.intervals import significant_leads
from ..metrics.names import HEADLINE
from .compare import PerPair, difference, interval

TABLE_COLUMNS = [(m.key, m.label) for m in HEADLINE]  # the paper's Tables 2 and 3 (metrics/names.py)


def _value(metrics: dict[str, float], key: str) -> float | None:
    """The table's number in %, or None where the metric has no pairs (shown as "–", never ranked)."""
    value = metrics.get(key)
    if value is None or not math.isfinite(value):
        return None
    return 100 * value  # every column is a rate: a fraction in the files, percent in the table


def format_table(rows: dict[str, dict[str, float]], markdown: bool = True,
                 pairs: dict[str, dict[str, list[PerPair]]] | None = None) -> str:
    """Rows of detectors in the layout of the paper's Tables 2 and 3; best bold, second underlined.

    With ``pairs`` (per detector and column, the per-pair values) each number gets ± the half-width of its 95%
    interval, and a lead is bold / underlined only when its paired interval over the next detector excludes zero.
    """
    header = ["detector"] + [name for _, name in TABLE_COLUMNS]
    ranks: dict[str, list[float]] = {}
    for key, _ in TABLE_COLUMNS:
        ranks[key] = sorted({v for m in rows.values() if (v := _value(m, key)) is not None}, reverse=True)
    leads = {key: _leads(rows, pairs, key) for key, _ in TABLE_COLUMNS} if pairs else {}
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for name, metrics in rows.items():
        cells = [name]
        for key, _ in TABLE_COLUMNS:
            v = _value(metrics, key)
            if v is None:
                cells.append("–")
                continue
            width = interval(pairs[name][key]) if pairs and pairs.get(name, {}).get(key) else None
            text = f"{v:.2f}" if width is None else f"{v:.2f} ± {width.half_width:.2f}"
            if pairs:
                first, second = leads[key]
                is_first, is_second = name == first, name == second
            else:
                is_first = len(rows) > 1 and bool(ranks[key]) and v == ranks[key][0]
                is_second = len(rows) > 2 and len(ranks[key]) > 1 and v == ranks[key][1]
            if markdown and is_first:
                text = f"**{text}**"
            elif markdown and is_second:
                text = f"<u>{text}</u>"
            cells.append(text)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _leads(rows: dict[str, dict[str, float]], pairs: dict[str, dict[str, list[PerPair]]], key: str
           ) -> tuple[str | None, str | None]:
    """The best detector if its paired lead over the second excludes zero, and the second likewise."""
    ranked = sorted((n for n in rows if _value(rows[n], key) is not None), key=lambda n: -_value(rows[n], key))
    return significant_leads(ranked, lambda a, b: difference(pairs[a][key], pairs[b][key]))


def mean_overall(runs: list[dict[str, float]]) -> dict[str, float]:
    """A group's row: the mean over its runs of every metric all of them have."""
    keys = set.intersection(*(set(r) for r in runs))
    return {k: float(sum(r[k] for r in runs) / len(runs)) for k in sorted(keys)
            if all(isinstance(r[k], (int, float)) for r in runs)}


def differences_table(rows: dict[str, dict[str, float]], pairs: dict[str, dict[str, list[PerPair]]]) -> str:
    """The first row's paired difference against every other row, per column: estimate [95% interval]; "tie"
    where the interval holds zero."""
    names = list(rows)
    first = names[0]
    header = ["", *[f"Δ{name}" for _, name in TABLE_COLUMNS]]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for other in names[1:]:
        cells = [f"{first} − {other}"]
        for key, _ in TABLE_COLUMNS:
            d = difference(pairs[first][key], pairs[other][key])
            cells.append("–" if d is None else d.as_difference())
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
