"""A run's folder, ``<runs_dir>/<run_name>/``: where it is, whether it already holds a run, making it ready.
A run never writes over another: an earlier run is resumed (``--ckpt_path``) or replaced on request
(``--overwrite true``), never mixed into."""

from __future__ import annotations

import shutil
from pathlib import Path

from ..config_checks import ConfigError


def holds_a_run(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds what a run writes: checkpoints, a CSV log or test metrics."""
    return (any((run_dir / "checkpoints").glob("*.ckpt")) or (run_dir / "csv" / "metrics.csv").exists()
            or (run_dir / "test_metrics.json").exists())


def run_folder(runs_dir: str | Path, run_name: str) -> Path:
    """``<runs_dir>/<run_name>``; a name that leaves ``runs_dir`` (``../x``, an absolute path) is refused: ``fit
    --overwrite`` deletes that folder."""
    runs, name = Path(runs_dir), str(run_name)
    folder = runs / name
    if not name or Path(name).is_absolute() or not folder.resolve().is_relative_to(runs.resolve()) \
            or folder.resolve() == runs.resolve():
        raise ConfigError(f"run_name: {name!r} is not a folder name inside runs_dir {runs_dir} (no '..', no "
                          "absolute path)")
    return folder


def prepare_run_folder(run_dir: Path, resuming: bool, overwrite: bool, announce: bool = True) -> None:
    """Refuse an earlier run in ``run_dir`` unless the run resumes or replaces it; make the folder and check that
    it can be written (an ``OSError`` naming it, else)."""
    if not resuming and holds_a_run(run_dir):
        if not overwrite:
            raise ConfigError(f"{run_dir} holds an earlier run (checkpoints or logs): resume it with --ckpt_path "
                              "last, choose another --run_name, or replace it with --overwrite true")
        if announce:
            print(f"--overwrite: removing the earlier run in {run_dir}")
        shutil.rmtree(run_dir)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / ".write_test").touch()
        (run_dir / ".write_test").unlink()
    except OSError as err:
        raise OSError(err.errno, f"cannot write the run folder ({err.strerror or err})", str(run_dir)) from err
