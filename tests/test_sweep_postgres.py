"""Workers on several machines: two worker processes share one study on a real PostgreSQL server; one is killed
mid-trial, its trial goes stale (heartbeat), is marked failed and is retried by the other worker.

`.ci/run` starts the server (`.ci/postgres`) and sets ``HYKEY_TEST_POSTGRES_URL``; elsewhere the test is skipped,
except under CI, where a missing server is an error."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from optuna.trial import TrialState

from hykey_lit.commands.sweep import main as sweep_main
from hykey_lit.sweep import load_spec, open_study
from hykey_lit.sweep.study import cell_of
from test_sweep import GRID_2X2, complete_by_cell, sweep_process, write_sweep

URL = os.environ.get("HYKEY_TEST_POSTGRES_URL")
if URL is None and os.environ.get("CI"):
    raise RuntimeError("CI must provide HYKEY_TEST_POSTGRES_URL (.ci/postgres starts the server)")
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(URL is None, reason="no PostgreSQL server: set HYKEY_TEST_POSTGRES_URL")]


def test_two_workers_on_postgres_survive_a_killed_worker(tmp_path: Path, tiny_data: dict) -> None:
    name = f"pg{os.getpid()}x{int(time.time())}"  # a fresh study on the shared server
    path = write_sweep(tmp_path, tiny_data, storage=URL, name=name, epochs=4, grace=4)
    spec = load_spec(path)
    assert sweep_main(["run", str(path), "--max-trials", "0"]) == 0  # create the study and queue the grid
    study = open_study(spec)
    assert len(study.get_trials(states=(TrialState.WAITING,))) == 4
    doomed, survivor = sweep_process("worker", str(path)), sweep_process("worker", str(path))
    runs = tmp_path / "runs" / study.study_name

    def doomed_trial() -> list:
        return [t for t in study.get_trials(states=(TrialState.RUNNING,))
                if t.user_attrs.get("worker", "").endswith(f":{doomed.pid}")
                and (runs / cell_of(t) / "checkpoints" / "last.ckpt").exists()]

    start = time.monotonic()
    while not doomed_trial():
        assert time.monotonic() - start < 240, "the first worker never got to a checkpoint"
        assert doomed.poll() is None, "the first worker exited before it could be killed"
        time.sleep(0.3)
    killed = doomed_trial()[0]
    doomed.send_signal(signal.SIGKILL)
    doomed.wait()
    assert survivor.wait(timeout=400) == 0

    trials = {t.number: t for t in open_study(spec).trials}
    done = complete_by_cell(open_study(spec))
    assert sorted(done) == sorted(c["name"] for c in GRID_2X2) and all(len(v) == 1 for v in done.values())
    assert trials[killed.number].state == TrialState.FAIL
    retry = next(t for t in trials.values() if t.system_attrs.get("failed_trial") == killed.number)
    assert retry.state == TrialState.COMPLETE and cell_of(retry) == cell_of(killed)
    assert retry.user_attrs["worker"].endswith(f":{survivor.pid}") and "resumed_from" in retry.user_attrs
