"""``python -m hykey_lit.sweep.ddp_trial CONFIG.json OUTCOME.json``: one multi-device (DDP) trial in its own
process. Lightning's launcher runs this same command once per extra device (``LOCAL_RANK`` > 0); rank 0 writes
the outcome for the worker.

The config file lies in the run folder, where anyone who can write there could replace it, and a config names
classes that jsonargparse imports: every rank reads it only if its SHA-256 is the one the worker put in the
environment (``HYKEY_TRIAL_CONFIG_SHA256``, inherited by the ranks Lightning starts)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from ..training.run import run_fit
from .spec import SweepSpecError
from .worker import DIGEST_VARIABLE, config_digest, outcome_record


def main(config_path: str, outcome_path: str) -> int:
    text = Path(config_path).read_text()
    if os.environ.get(DIGEST_VARIABLE) != config_digest(text):
        raise SweepSpecError(f"{config_path}: not the trial config its worker wrote (its SHA-256 differs from "
                             f"{DIGEST_VARIABLE}): refused, nothing in it was run")
    outcome = run_fit(json.loads(text), announce=False)
    if os.environ.get("LOCAL_RANK", "0") == "0" and int(os.environ.get("NODE_RANK", "0")) == 0:
        Path(outcome_path).write_text(json.dumps(outcome_record(outcome), indent=1))
    return 0


if __name__ == "__main__":
    from ..cli import run_command

    run_command(lambda: main(*sys.argv[1:3]))
