"""One pool of CPU threads for OpenCV's robust estimators.

OpenCV releases the GIL, and RANSAC / USAC-MAGSAC seed their random generators per call, so independent
estimates (MHA's five homographies, the pose pairs of a batch) give the same results on any thread, in any
order (tested), and run side by side on the CPU's cores while the main thread goes on."""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor


@functools.cache
def cpu_pool() -> ThreadPoolExecutor:
    """The process's pool: as many threads as the CPUs it may run on, at most 8."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return ThreadPoolExecutor(max_workers=max(1, min(cpus, 8)), thread_name_prefix="hykey-ransac")


if hasattr(os, "register_at_fork"):  # a forked child (a DataLoader worker) has none of the parent's threads
    os.register_at_fork(after_in_child=cpu_pool.cache_clear)
