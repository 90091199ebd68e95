"""``frame_log.csv``: per-frame HSI exposure (µs) and the raw robot end-effector pose (docs/protocol.md, Dataset
format)."""

from __future__ import annotations

import csv
from pathlib import Path

from .errors import SceneError, read_csv_rows

FRAME_LOG_COLUMNS = ["frame_id", "camera_exposure_hsi", "camera_exposure_rgb", "link_position_x",
                     "link_position_y", "link_position_z", "link_orientation_x", "link_orientation_y",
                     "link_orientation_z", "link_orientation_w"]


def read_exposures(path: str | Path) -> dict[int, float]:
    """frame_id -> HSI exposure in µs."""
    path = Path(path)
    rows = read_csv_rows(path, "frame log", ["frame_id", "camera_exposure_hsi"])
    out = {}
    for line, row in enumerate(rows, start=2):
        try:
            frame_id, exposure = int(row["frame_id"]), float(row["camera_exposure_hsi"])
        except (TypeError, ValueError) as exc:
            raise SceneError(path, f"line {line}: not a number ({exc})") from exc
        if frame_id in out:
            raise SceneError(path, f"line {line}: frame_id {frame_id} appears twice")
        out[frame_id] = exposure
    return out


def write_frame_log(path: str | Path, rows: list[dict[str, float]]) -> None:
    """Write rows with the columns of ``FRAME_LOG_COLUMNS`` (missing values left empty)."""
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FRAME_LOG_COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, "") for k in FRAME_LOG_COLUMNS})
