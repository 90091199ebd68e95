"""The one exception users meet for bad data."""

from __future__ import annotations

import tokenize
from pathlib import Path

from ...errors import Refusal

# what np.load raises for a file that is not a whole .npy or .npz: a header that does not parse, a short file, a
# shape of no size, a zip member of an unknown compression
NPY_ERRORS = (OSError, ValueError, EOFError, OverflowError, MemoryError, SyntaxError, tokenize.TokenError,
              NotImplementedError)


class SceneError(ValueError, Refusal):
    """A scene folder or one of its files is missing, malformed or inconsistent.

    The message starts with the offending path, then says what is wrong, e.g.
    ``SceneError: K4_lap_close_acquisition_.../hsi_poses.csv: no pose for frame 1200``.
    """

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{_short(self.path)}: {problem}")


def _short(path: Path) -> str:
    """The path from its scene folder on (or the last three parts), which is what a user recognises."""
    parts = path.parts
    for i, part in enumerate(parts):
        if "acquisition" in part or part in ("calibration",):
            return str(Path(*parts[i:]))
    return str(Path(*parts[-3:])) if len(parts) > 3 else str(path)


def read_csv_rows(path: Path, what: str, columns: list[str]) -> list[dict[str, str]]:
    """Rows of a CSV file as dicts; an unreadable file, no rows or missing ``columns`` is a SceneError."""
    import csv

    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise SceneError(path, f"unreadable {what} ({exc})") from exc
    if not rows:
        raise SceneError(path, f"no rows in the {what}")
    missing = [c for c in columns if c not in rows[0]]
    if missing:
        raise SceneError(path, f"missing columns {missing}")
    return rows
