"""The one results-table renderer (``metrics.table``) and the one per-pair file reader (``metrics.pair_files``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from hykey_lit.metrics.intervals import Interval, paired_difference
from hykey_lit.metrics.pair_files import PairFileError, pair_values, read_pair_file
from hykey_lit.metrics.table import FIRST, SECOND, Cell, Table, ranked_column


def test_marks_follow_the_printed_values_without_intervals() -> None:
    cells = ranked_column([0.5012, 0.7, None, 0.5008, 0.2])
    assert [c.mark for c in cells] == [SECOND, FIRST, None, SECOND, None]  # 0.50 and 0.50 tie as printed
    assert [c.text for c in cells] == ["0.50", "0.70", "–", "0.50", "0.20"]
    assert [c.mark for c in ranked_column([3.0])] == [None]  # one row leads nothing
    assert [c.mark for c in ranked_column([3.0, 1.0])] == [FIRST, None]  # two rows: no second
    assert all(c.mark is None for c in ranked_column([3.0, 2.0, 1.0], marks=False))


def test_marks_with_intervals_go_only_to_leads_that_exclude_zero() -> None:
    rng = np.random.default_rng(0)
    base = rng.normal(0.5, 0.2, size=200)
    # rows 0 and 1 tie (0.005 apart, noise 0.1 a pair); 1 leads 2 by 0.2; 2 and 3 tie
    runs = [base + offset + rng.normal(0, 0.1, size=200) for offset in (0.2, 0.195, 0.0, -0.001)]
    values = [float(r.mean()) for r in runs]
    widths = [Interval(v, v - 0.01, v + 0.01) for v in values]

    def lead(i: int, j: int) -> Interval:
        return paired_difference(runs[i], runs[j])

    cells = ranked_column(values, widths, lead)
    assert [c.mark for c in cells] == [None, None, None, None]  # the best's lead over the second is noise
    cells = ranked_column(values[1:], widths[1:], lambda i, j: lead(i + 1, j + 1))
    assert [c.mark for c in cells] == [FIRST, None, None]  # its lead is real; the second's over the third is not
    assert cells[0].text == f"{values[1]:.2f} ± 0.01"


def test_markdown_and_latex_render_the_same_cells() -> None:
    table = Table(["", "L_pk", "Rep AUC"], [["a_b", "x", Cell("50.10 ± 1.20", FIRST)],
                                             ["c", "", Cell("40.00", SECOND)]], labels=2)
    assert table.markdown().splitlines() == ["|  | L_pk | Rep AUC |", "|---|---|---|",
                                             "| a_b | x | **50.10 ± 1.20** |", "| c |  | <u>40.00</u> |"]
    tex = table.latex().splitlines()
    assert tex[0] == r"\begin{tabular}{lcr}"
    assert tex[4] == r"a\_b & \checkmark & \textbf{50.10 $\pm$ 1.20} \\"  # escaped inside the mark too
    assert tex[5] == r"c &  & \underline{40.00} \\"
    aligned = Table(["metric", "value"], [["a", "1.00 %"], ["long name", "2"]]).markdown(aligned=True)
    assert aligned.splitlines() == ["| metric    |  value |", "|-----------|-------:|", "| a         | 1.00 % |",
                                    "| long name |      2 |"]


def _write(path: Path, rows: list[dict[str, object]]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        writer.writeheader()
        writer.writerows(rows)


def test_evaluate_and_fit_files_give_the_same_pair_ids(tmp_path: Path) -> None:
    planar = {f"{m}@{t:g}": 0.5 for m in ("rep", "ms", "mma", "mha") for t in (1, 3, 5, 10, 20)}
    _write(tmp_path / "planar.csv", [{"scene": "s1", "frame0": 3, **planar}])
    _write(tmp_path / "pose.csv", [{"scene": "s1", "frame0": 3, "frame2": 6, "error_deg": 4.0}])
    _write(tmp_path / "test_pairs.csv", [{"kind": "planar", "source": "", "scene": "s1", "frame0": 3, **planar},
                                         {"kind": "pose", "source": "", "scene": "s1", "frame0": 3, "frame2": 6,
                                          "error_deg": 12.0}])
    fit = read_pair_file(tmp_path / "test_pairs.csv")
    evaluate = {**read_pair_file(tmp_path / "planar.csv"), **read_pair_file(tmp_path / "pose.csv")}
    assert set(fit) == set(evaluate) == {("planar", "", "s1", "3", ""), ("pose", "", "s1", "3", "6")}
    assert pair_values(evaluate, "pose/maa@5") == {("pose", "", "s1", "3", "6"): 100.0}
    assert pair_values(fit, "pose/maa@5") == {("pose", "", "s1", "3", "6"): 0.0}
    assert pair_values(fit, "planar/mma_auc", 1.0) == pytest.approx({("planar", "", "s1", "3", ""): 0.5})
    assert read_pair_file(tmp_path / "missing.csv") == {}


def test_a_file_that_is_no_per_pair_file_is_refused_by_name(tmp_path: Path) -> None:
    bad = tmp_path / "test_pairs.csv"
    bad.write_text("kind,source\nplanar,x\n")  # no scene column
    with pytest.raises(PairFileError, match="test_pairs.csv: not a per-pair results file"):
        read_pair_file(bad)
    bad.write_bytes(b"\xff\xfe\x00scene\n")
    with pytest.raises(PairFileError, match="not a per-pair results file"):
        read_pair_file(bad)
