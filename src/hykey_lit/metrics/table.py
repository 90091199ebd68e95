"""The one renderer of results tables: ``evaluate``'s comparison (the paper's Tables 2 and 3), the sweeps' report
(the paper's Table 1) and ``fit``'s test table, in Markdown or LaTeX.

A metric column is ranked as the paper ranks it: the best value bold, the second underlined. Where the column has
intervals (per-pair values of every row), a number shows ± the half-width of its 95% interval and a mark goes
only to a lead whose paired interval excludes zero (``metrics.intervals.significant_leads``); without intervals
the marks follow the values as printed (two decimals), and need two rows (bold) or three (underline) to mean
anything."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from .intervals import Interval, significant_leads

FIRST, SECOND = "first", "second"


@dataclass(frozen=True)
class Cell:
    text: str
    mark: str | None = None  # FIRST (bold) or SECOND (underlined)


def ranked_column(values: Sequence[float | None], intervals: Sequence[Interval | None] | None = None,
                  lead: Callable[[int, int], Interval | None] | None = None, missing: str = "–",
                  marks: bool = True, higher_is_better: bool = True) -> list[Cell]:
    """One metric column, a cell per row: ``values`` in the table's unit, ``intervals`` per row (or None), and
    ``lead(i, j)`` the paired interval of row i minus row j (used where some row has an interval). An error
    (``higher_is_better=False``) ranks its lowest value first."""
    intervals = list(intervals) if intervals is not None else [None] * len(values)
    present = [i for i, v in enumerate(values) if v is not None]
    sign = 1.0 if higher_is_better else -1.0
    first: int | None = None
    second: int | None = None
    if marks and lead is not None and any(w is not None for w in intervals):
        ranked = sorted(present, key=lambda i: -sign * values[i])  # type: ignore[operator]

        def better(i: int, j: int) -> Interval | None:
            d = lead(i, j)
            return d if d is None or higher_is_better else Interval(-d.estimate, -d.high, -d.low)

        first, second = significant_leads(ranked, better)
    shown = sorted({round(values[i], 2) for i in present}, reverse=higher_is_better)  # type: ignore[arg-type]
    by_value = marks and first is None and not any(w is not None for w in intervals)
    cells = []
    for i, v in enumerate(values):
        if v is None:
            cells.append(Cell(missing))
            continue
        w = intervals[i]
        text = f"{v:.2f}" if w is None else f"{v:.2f} ± {w.half_width:.2f}"
        mark = FIRST if i == first else SECOND if i == second else None
        if by_value and len(present) > 1 and round(v, 2) == shown[0]:
            mark = FIRST
        elif by_value and len(present) > 2 and len(shown) > 1 and round(v, 2) == shown[1]:
            mark = SECOND
        cells.append(Cell(text, mark))
    return cells


@dataclass
class Table:
    """A header and rows of cells (a plain string is an unmarked cell); the first ``labels`` columns name the row
    (left-aligned), the others hold numbers."""

    header: list[str]
    rows: list[list[Cell | str]] = field(default_factory=list)
    labels: int = 1

    def _cells(self) -> list[list[Cell]]:
        return [[c if isinstance(c, Cell) else Cell(c) for c in row] for row in self.rows]

    def markdown(self, aligned: bool = False) -> str:
        """Bold / underline as ``**x**`` / ``<u>x</u>``; ``aligned``: padded columns, numbers right-aligned."""
        body = [[f"**{c.text}**" if c.mark == FIRST else f"<u>{c.text}</u>" if c.mark == SECOND else c.text
                 for c in row] for row in self._cells()]
        if not aligned:
            lines = ["| " + " | ".join(self.header) + " |", "|" + "|".join("---" for _ in self.header) + "|"]
            return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in body])
        widths = [max([len(h), *(len(row[j]) for row in body)]) for j, h in enumerate(self.header)]

        def line(row: Sequence[str]) -> str:
            return "| " + " | ".join(c.ljust(w) if j < self.labels else c.rjust(w)
                                     for j, (c, w) in enumerate(zip(row, widths))) + " |"

        rule = "|" + "|".join("-" * (w + 2) if j < self.labels else "-" * (w + 1) + ":" for j, w in enumerate(widths))
        return "\n".join([line(self.header), rule + "|", *(line(row) for row in body)])

    def latex(self) -> str:
        """A booktabs tabular; an ``x`` in a label column is a check mark."""
        def esc(s: str) -> str:
            return (s.replace("_", r"\_").replace("%", r"\%").replace("&", r"\&").replace("±", r"$\pm$")
                    .replace("Δ", r"$\Delta$"))

        def cell(c: Cell) -> str:
            text = esc(c.text)
            return rf"\textbf{{{text}}}" if c.mark == FIRST else rf"\underline{{{text}}}" if c.mark == SECOND \
                else text

        lines = [r"\begin{tabular}{" + "l" + "c" * (self.labels - 1) + "r" * (len(self.header) - self.labels) + "}",
                 r"\toprule", " & ".join(esc(h) for h in self.header) + r" \\", r"\midrule"]
        for row in self._cells():
            cells = [r"\checkmark" if j < self.labels and c.text == "x" else cell(c) for j, c in enumerate(row)]
            lines.append(" & ".join(cells) + r" \\")
        return "\n".join([*lines, r"\bottomrule", r"\end{tabular}"])
