"""Starting a sweep's workers on this machine: the synthetic data generated once before they start, one worker
process per GPU (or the cores shared out between them)."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys

from .spec import SweepSpec
from .trial_config import parse_sets, trial_config


def prepare_data(spec: SweepSpec, args: argparse.Namespace) -> None:
    """Generate the synthetic dataset before workers start, so that they do not race to write it."""
    from ..data import HyKeyDataModule

    config = trial_config(spec, args.scale, {}, parse_sets(args.set))
    data = dict(config.get("data") or {})
    if data.get("synthetic"):
        HyKeyDataModule(**data).prepare_data()


def spawn_workers(args: argparse.Namespace, storage: str | None) -> int:
    n = args.workers
    gpus = _visible_gpus()
    procs = []
    for i in range(n):
        cmd = [sys.executable, "-m", "hykey_lit.sweep", "worker", str(args.file)]
        if args.scale:
            cmd += ["--scale", args.scale]
        if storage:
            cmd += ["--storage", storage]
        if args.max_trials is not None:
            cmd += ["--max-trials", str(args.max_trials)]
        if args.replicates is not None:
            cmd += ["--replicates", str(args.replicates)]
        if args.cells:
            cmd += ["--cells", args.cells]
        for item in args.set:
            cmd += ["--set", item]
        env = dict(os.environ)
        if gpus:
            env["CUDA_VISIBLE_DEVICES"] = gpus[i % len(gpus)]  # one trial per GPU
        else:
            env["HYKEY_SWEEP_THREADS"] = str(max(1, (os.cpu_count() or 1) // n))  # share the cores
        procs.append(subprocess.Popen(cmd, env=env))
    try:
        codes = [p.wait() for p in procs]
    except KeyboardInterrupt:
        for p in procs:
            p.send_signal(signal.SIGINT)
        codes = [p.wait() for p in procs]
    return max(codes) if codes else 0


def _visible_gpus() -> list[str]:
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        return [g for g in visible.split(",") if g.strip()]
    try:
        import torch

        return [str(i) for i in range(torch.cuda.device_count())]
    except Exception:  # noqa: BLE001 - no CUDA is fine: CPU workers
        return []
