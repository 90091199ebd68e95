"""The test table ``fit`` prints and writes (``test_metrics.md``): every metric of the test, one row each."""

from __future__ import annotations

from pathlib import Path


def _table_value(key: str, value: float) -> str:
    """Every rate (a fraction in the files) in percent, counts as counts."""
    name = key.rsplit("/", 1)[-1]
    if name in ("pairs", "failures"):
        return f"{value:.0f}"
    if name == "matches_per_pair":
        return f"{value:.1f}"
    return f"{100 * value:.2f} %"


def write_test_table(metrics: dict[str, float], path: Path, show: bool = True, caption: str = "") -> None:
    rows = [(k, _table_value(k, v)) for k, v in sorted(metrics.items())]
    width = max(len(k) for k, _ in rows) if rows else 10
    value_width = max([len("value"), *(len(v) for _, v in rows)])
    lines = [f"| {'metric'.ljust(width)} | {'value'.rjust(value_width)} |",
             f"|{'-' * (width + 2)}|{'-' * (value_width + 1)}:|"]
    lines += [f"| {k.ljust(width)} | {v.rjust(value_width)} |" for k, v in rows]
    table = "\n".join(lines) + (f"\n\n{caption}" if caption else "")
    if show:
        print(table)
    path.write_text(table + "\n")
