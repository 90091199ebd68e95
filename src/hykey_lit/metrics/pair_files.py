"""The one per-pair results schema and its one reader, for ``evaluate`` (``planar.csv``, ``pose.csv``), ``fit``'s
test (``test_pairs.csv``) and the sweeps' report.

A per-pair file is a CSV with one row per pair scored by ``metrics.scoring.PairScores``: the pair's id columns
(``kind``, ``source``, ``scene``, ``frame0``, ``frame2``; a file that holds one kind or one source may leave those
columns out), then its values (``rep@3``, ``mma@1``, ... as fractions for planar pairs; ``error_deg`` and the
localisation columns for every pair that has them). ``evaluate`` writes one file per kind, ``fit`` one file of
both kinds. The reader gives every row the same five-part id, so the intervals of ``metrics.intervals`` line up
the same pairs whichever command wrote them (docs/metrics.md, "Per-pair files")."""

from __future__ import annotations

import csv
import functools
from pathlib import Path

from ..errors import Refusal
from .intervals import PairValues, pair_kind, pair_value

PairId = tuple[str, str, str, str, str]


class PairTable(dict[PairId, dict[str, str]]):
    """{pair id: row} of one file, which it names (``path``) in any refusal of its values."""

    def __init__(self, path: Path, rows: dict[PairId, dict[str, str]]) -> None:
        super().__init__(rows)
        self.path = path


# the kind of the pairs of a file that holds one kind (evaluate's), by its name
FILE_KIND = {"planar.csv": "planar", "pose.csv": "pose"}


class PairFileError(Refusal, ValueError):
    """A per-pair file that is not one; the message names the file."""


def pair_id(row: dict[str, str], kind: str = "") -> PairId:
    """The pair's id: its kind (the file's where the row has none), source, scene and frames ("" where absent)."""
    return (row.get("kind") or kind, row.get("source") or "", row["scene"], row["frame0"], row.get("frame2") or "")


@functools.lru_cache(maxsize=256)
def _read(path: str, mtime_ns: int) -> PairTable:
    """One file read once per report (keyed on its modification time, so a rewritten file is read again)."""
    kind = FILE_KIND.get(Path(path).name, "")
    try:
        with open(path, newline="") as f:
            rows = {}
            for line, r in enumerate(csv.DictReader(f), start=2):
                if None in r or None in r.values():  # DictReader's marks of a row longer or shorter
                    raise csv.Error(f"line {line} does not have the header's number of fields")
                rows[pair_id(r, kind)] = r
            return PairTable(Path(path), rows)
    except (KeyError, UnicodeDecodeError, csv.Error) as err:  # a results file is data like any other input
        raise _refuse(Path(path), err) from None


def _refuse(path: Path, err: Exception) -> PairFileError:
    return PairFileError(f"{path}: not a per-pair results file ({type(err).__name__}: "
                         f"{' '.join(str(err).split())[:120]})")


def read_pair_file(path: Path) -> PairTable:
    """{pair id: row} of a per-pair file; an empty table for a missing or empty file (no pairs of that kind)."""
    if not path.is_file() or path.stat().st_size == 0:
        return PairTable(path, {})
    return _read(str(path), path.stat().st_mtime_ns)


def pair_values(table: PairTable, key: str, scale: float = 100.0) -> PairValues:
    """{pair id: value x scale} of one metric (``planar/mma_auc``, ``pose/maa@10``) on the pairs of its kind."""
    kind = pair_kind(key)
    try:
        return {k: scale * value for k, row in table.items()
                if k[0] == kind and (value := pair_value(key, row)) is not None}
    except (KeyError, ValueError) as err:  # a column missing or a value that is no number
        raise _refuse(table.path, err) from None
