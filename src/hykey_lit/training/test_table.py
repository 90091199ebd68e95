"""The test table ``fit`` prints and writes (``test_metrics.md``): every metric of the test, one row each
(rendered by ``metrics.table``)."""

from __future__ import annotations

from pathlib import Path

from ..metrics.table import Cell, Table


def _table_value(key: str, value: float) -> str:
    """Every rate (a fraction in the files) in percent, counts as counts, the localisation in px."""
    name = key.rsplit("/", 1)[-1]
    if name in ("pairs", "failures"):
        return f"{value:.0f}"
    if name == "matches_per_pair":
        return f"{value:.1f}"
    if name.startswith("loc"):
        return f"{value:+.3f} px" if name.startswith(("loc_dx", "loc_dy")) else f"{value:.3f} px"
    return f"{100 * value:.2f} %"


def write_test_table(metrics: dict[str, float], path: Path, show: bool = True, caption: str = "") -> None:
    body: list[list[Cell | str]] = [[k, _table_value(k, v)] for k, v in sorted(metrics.items())]
    table = Table(["metric".ljust(10) if not body else "metric", "value"], body).markdown(aligned=True)
    table += f"\n\n{caption}" if caption else ""
    if show:
        print(table)
    path.write_text(table + "\n")
