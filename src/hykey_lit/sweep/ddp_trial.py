"""``python -m hykey_lit.sweep.ddp_trial CONFIG.json OUTCOME.json``: one multi-device (DDP) trial in its own
process. Lightning's launcher runs this same command once per extra device (``LOCAL_RANK`` > 0); rank 0 writes
the outcome for the worker."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from ..fit import run_fit
from .worker import outcome_record


def main(config_path: str, outcome_path: str) -> int:
    outcome = run_fit(json.loads(Path(config_path).read_text()), announce=False)
    if os.environ.get("LOCAL_RANK", "0") == "0" and int(os.environ.get("NODE_RANK", "0")) == 0:
        Path(outcome_path).write_text(json.dumps(outcome_record(outcome), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
