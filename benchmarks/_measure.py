"""Timing and peak-memory helpers shared by the benchmarks."""

from __future__ import annotations

import inspect
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch
import yaml

from hykey_lit import HyKeyNet
from hykey_lit.configs import packaged_config
from hykey_lit.cpu_backend.cpu_memory import allocated_bytes


def preset_widths(name: str) -> tuple[tuple[int, ...], int]:
    """The HyKeyNet channels and descriptor size of a packaged config (``demo``, ``paper``), read from the file,
    so that a benchmark's "demo" row follows the recipe when a search moves it; a width the config leaves out is
    HyKeyNet's default."""
    with open(packaged_config(name)) as f:
        config = yaml.safe_load(f)
    args = config.get("model", {}).get("network", {}).get("init_args", {}) or {}
    defaults = inspect.signature(HyKeyNet).parameters
    return (tuple(args.get("channels", defaults["channels"].default)), int(args.get("dim", defaults["dim"].default)))


def widths_label(name: str, channels: tuple[int, ...], dim: int) -> str:
    """``demo (16/32/64, D 32)``: a preset named with its widths."""
    return f"{name} ({'/'.join(map(str, channels))}, D {dim})"


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _cpu_bytes() -> int:
    """malloc's allocated bytes where glibc reports them (right when freed memory is kept for reuse, where
    the resident set stays at an earlier peak), else the resident set."""
    allocated = allocated_bytes()
    return _rss_bytes() if allocated is None else allocated


class PeakMemory:
    """Peak memory above the starting point while the block runs: CUDA allocator peak on a GPU, malloc's
    allocated bytes (or the resident set) sampled every 2 ms on the CPU (PyTorch's CPU allocator keeps no
    peak counter)."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.peak = 0

    def __enter__(self) -> PeakMemory:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
            torch.cuda.reset_peak_memory_stats(self.device)
            self._base = torch.cuda.memory_allocated(self.device)
        else:
            self._base = _cpu_bytes()
            self._stop = threading.Event()
            self._max = self._base

            def sample() -> None:
                while not self._stop.is_set():
                    self._max = max(self._max, _cpu_bytes())
                    time.sleep(0.002)

            self._thread = threading.Thread(target=sample, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
            self.peak = torch.cuda.max_memory_allocated(self.device) - self._base
        else:
            self._stop.set()
            self._thread.join()
            self.peak = max(self._max, _cpu_bytes()) - self._base


@dataclass
class Measurement:
    seconds: float  # median seconds per call
    peak_mb: float


def measure(fn: Callable[[], object], device: torch.device, repeats: int = 3, warmup: int = 1) -> Measurement:
    """Median wall time of ``fn`` over ``repeats`` calls after ``warmup``, and the peak memory over them."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda *_: None)
    for _ in range(warmup):
        fn()
    sync(device)
    times = []
    with PeakMemory(device) as mem:
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            sync(device)
            times.append(time.perf_counter() - start)
    times.sort()
    return Measurement(times[len(times) // 2], mem.peak / 2**20)


def measure_rounds(fns: dict[str, Callable[[], object]], device: torch.device, rounds: int = 5,
                   warmup: int = 1) -> dict[str, list[float]]:
    """Wall seconds of each of ``fns`` in every round, the functions one after the other within a round (in
    turn first): on a shared VM whose speed drifts by tens of percent over seconds, a ratio within a round
    compares like with like, where medians taken minutes apart may not."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda *_: None)
    names = list(fns)
    for _ in range(warmup):
        for name in names:
            fns[name]()
    sync(device)
    times: dict[str, list[float]] = {name: [] for name in names}
    for r in range(rounds):
        for name in names[r % len(names):] + names[:r % len(names)]:
            start = time.perf_counter()
            fns[name]()
            sync(device)
            times[name].append(time.perf_counter() - start)
    return times


def print_table(headers: list[str], rows: list[list[str]]) -> None:
    """A GitHub-markdown table on stdout."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    print("| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print("| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |")
